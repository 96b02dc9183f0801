"""dyngrasp expert: hybrid model, multi-phase OCP and the FT-CDDP solver (see ``expert.solver``)."""
