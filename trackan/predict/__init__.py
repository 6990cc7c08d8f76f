"""Estimation of what a controller would do on the robot: which controller made the log
(`logged`), and prediction intervals for the replayed metrics (`intervals`)."""
