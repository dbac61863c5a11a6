"""Examples of using psl-gym; each module says how to run it."""
