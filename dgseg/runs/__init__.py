"""The ways of computing an answer from a case: ``transient`` (time stepping), ``steady``
(x-marching), ``exact`` (the exact solutions on a mesh); ``compose`` turns a case into the
pieces they share."""
