"""Discontinuous Galerkin machinery: reference tables, Riemann solvers, semidiscretisations,
limiters and SSP Runge-Kutta time stepping (see docs/numerics.md)."""
