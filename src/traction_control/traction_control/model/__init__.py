"""Vehicle models: the tyre, the controller's internal model (eq. 1-18), the plant."""
