"""The versioned specs every part shares (docs/contracts.md): `obs_v1` (the policy's
observation), `act_v1` (its action and the gait it maps to), `cpg_v1` (the oscillator's
constants) and `state` (the surrogate's state fields). Plain constants and NumPy only."""
