"""IO layer: files in and out: simulation results (npz and CSV, written atomically,
`results`) and MuJoCo models (`mjcf`)."""
