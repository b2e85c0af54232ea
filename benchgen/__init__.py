"""benchgen: benchmark captures made here, since no dataset can be downloaded.

Procedural articulated objects (``benchgen.procedural``: ``twin`` models built from primitives, with
textures from ``benchgen.textures``; ``benchgen.families``: seeded randomized families in metres, split
into dev / test seeds by ``benchgen.suite``), rendered at both states through the same MuJoCo code path a
user's asset goes through (``sim_checks.render``) and written in the capture format by ``gear.io``
(``benchgen.synth``), with optional capture noise (``benchgen.noise``).
Imports ``twin``, ``sim_checks.render`` and ``gear.io``; never a reconstruction stage.
"""
