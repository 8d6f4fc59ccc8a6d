"""DEM simulation: scenes, the numba engine, pile preparation, measures.

Data flow: scene (TOML) -> `pile.make_pile` -> State -> `engine.Engine.run`
-> snapshots (`io`) -> `measure` (packing fractions). The freeze-thaw
protocol (`freeze_thaw`) drives the same engine.
"""
