"""Executing plans under delays: dependency graphs, the live executor, the delay simulator."""
