"""Shipped behaviour policies (`<env>-medium.json` + `.msgpack`), made by `activerl behavior export`.

Each JSON file records the command, seed and training steps that produced the policy and its
evaluation, so the medium datasets regenerate from these files without retraining.
"""
