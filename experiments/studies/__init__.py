"""One-off studies behind numbers in docs/ (each module's docstring says which); run from the
repository root, ``python -m experiments.studies.<module>`` or as a script."""
