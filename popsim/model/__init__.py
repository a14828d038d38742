"""The data of the model, plain Python: the tables every other part derives from (tables.py),
the parameters with units and sources (parameters.py), the valve models (valve_models.py),
body size (body.py), the paper's cases (cases.py), the clinical columns (clinical.py) and the
defaults the command line and the library share (defaults.py)."""
