"""The model format: what the generator (``modelgen``) and the runtime (``coopctl``) share.

Standard parameters and URDF-style inertials (:mod:`.inertial`), the base-parameter method
(:mod:`.identifiability`), the manifest of a generated model and its content-hash checks
(:mod:`.manifest`), building, verifying and loading compiled libraries (:mod:`.build`), and
the errors every command reports without a traceback (:mod:`.errors`). It imports neither
``modelgen`` nor the rest of ``coopctl``: data flows one way, robot file → modelgen →
generated model → runtime, and both ends speak this format.
"""
