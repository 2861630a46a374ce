"""Algebra layer: the screw algebra of the paper, the phase state, and the small
linear algebra and safe elementary functions of the hot loop (`screws`, `phase`,
`linalg`, `safe_math`)."""
