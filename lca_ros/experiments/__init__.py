"""The simulation code: the paper's studies (tables 1-3, figures; :mod:`.studies`) and the benchmark (:mod:`.bench`).

It imports the API, core and scenarios (the bench also the launcher); the data it runs on is the top-level ``sim/``.
"""
