"""sains orchestrator: scenarios, the SSP system description, co-simulation masters,
results, plots and Monte Carlo studies."""
