"""The NMPC traction controller: OCP (eq. 22-24), solvers, delay compensation (eq. 21)."""
