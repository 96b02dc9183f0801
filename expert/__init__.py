"""expert: the hybrid two-body model, the multi-phase OCP of Table I and its FT-CDDP solver."""
