"""Virtual patients conditioned on real data (docs/calibration.md).

- ``observables``: what a clinic measures, each read from a cohort table's columns;
- ``targets``: a real population's published statistics of those observables (TOML);
- ``weights``: maximum-entropy weights that make a wide cohort match them;
- ``population``: a cohort table weighted to a population, and the fit;
- ``definition``: a cohort definition fitted to a population, the numerics (weights in, a
  definition's text out); ``definition_run``: that fit as a run (OUT.iterations/, resume,
  locks, its words); ``toml_text``: a definition, or any table, written as TOML;
- ``patient``: one patient's measurements and the model of their posterior over the model's
  uncertain parameters; ``posterior``: its sampler (emcee) and diagnostics; ``predictive``:
  the posterior's members as a cohort table, and the posterior predictive check;
- ``whatif``: the posterior members re-simulated with a new valve, heart rate or contractility;
- ``arguments``: the Python functions' arguments checked (popsim.api.calibration).
"""
