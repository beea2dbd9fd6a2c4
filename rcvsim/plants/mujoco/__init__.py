"""The MuJoCo RCV plant: MJCF built from params.yaml, tyre model, actuation, the Plant."""
