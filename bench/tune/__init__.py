"""bench tune: find the filter's and the controller's parameters automatically (optuna)."""
