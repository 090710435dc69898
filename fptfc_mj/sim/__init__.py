"""Everything that knows MuJoCo: scene composition, the plant, the step loop."""
