"""The prose of BENCHMARKS.md's identification section (``benchmarks.report_identify``)."""

IDENTIFY = """\
What a Levenberg-Marquardt iteration of `identify` costs against its forward pass, and which line
applies (the tables below are rendered from `benchmarks/results_identify.json`, one run of
`python -m benchmarks.identify_cost` on the shared 2-core machine at a load average of 3.5-3.9: upper
bounds; the CPU seconds of the process are the figure the other jobs inflate least). A second run
at a load of 1.7-2.2, not stored, had every time 1.5x-2x longer, the pinned core busy with other
jobs, and the same picture: the gradient 8.8x -> 4.3x, the linearisation 11.1x -> 10.4x (0.85x ->
0.80x per column), one step 13.8x -> 14.2x, the compiled fit 3.19 -> 0.99 s.

- **Which measure the 4x line applies to.** The line is reverse mode's cheap-gradient bound: the
  gradient of one scalar in any number of unknowns for a few times the scalar's cost. In the
  identifier it applies to the gradient of the cost 0.5 |r|^2 in all 89 unknowns (first row of the
  targets: **12.5x -> 4.19x**; 3.9x-4.3x over the ad-hoc runs while it was built, loads 3.5-4.5: at
  the line, not reliably under it). The iteration itself takes no gradient: it needs the Jacobian
  of 20,001 residuals in 89 unknowns, by reverse mode one backward pass per residual, by forward
  mode one tangent per column. Forward mode it is, and as each segment depends on the plant and on
  its own 4 states only, 13 tangents carry all 89 columns; a Jacobian of n columns costs up to n
  tangents, so the line applies per column (second row: 1.06x -> 0.88x of a forward pass per column,
  under 1 because the tangents share the forward pass's sines and cosines; per unknown, 89 columns
  from 13 tangents, 0.15x -> 0.13x). The whole linearisation (third row, 13.8x -> 11.4x) has no
  constant line: it grows with the tangents.
- **What changed** (furuta_jax/identify; the fit's combinations and friction are the same to 6e-14
  relative, their standard errors to 2e-13, the same 6 steps): (1) the Jacobian comes with its
  residuals (`shooting.value_and_jacfwd`: one `jax.jvp` per column of the identity, vmapped, the
  forward pass not batched so run once; `jax.jacfwd` dropped the values and the iteration ran the
  residuals again); (2) the 13 tangents are carried through all segments at once (a tangent of state
  i moves state i of every segment, and each segment sees its own column): 14.3 -> 11.4 ms ad hoc
  against a Jacobian per segment, vmapped; (3) the normal equations' blocks J^T J and J^T r per
  segment are formed in the same compiled program: the Jacobian (20 x 1,000 x 13 float64, 2 MB) is no
  longer copied to NumPy and multiplied there (`einsum`: before, 5.8 ms of the linearisation's 23 ms,
  the table's *linearisation* less *the Jacobian's compiled program*); (4) the cost of a trial step is one compiled program (the parametrisation and the prior
  had run op by op: 1.66x -> 1.11x a forward pass); (5) the segments' sin and cos are the
  simulator's vectorised ones (`furuta_jax._internal.linalg.sincos`, within 2 ulp of libm; XLA:CPU's
  float64 ones run one element at a time): the forward pass 1.67 -> 0.93 ms, so every ratio above has
  the smaller denominator; (6) each RK4 step of a segment is a `jax.checkpoint` that keeps its sines
  and cosines (`furuta_jax._internal.remat.STAGE_POLICY`): reverse mode re-runs the step instead of
  storing and reading back its intermediates, 20.9 -> 3.9 ms for the gradient (forward mode and the
  values unchanged; a checkpoint per stage instead 4.3x, both nested 4.5x-4.6x); (7) the summary's
  segment states are one compiled program: a `vmap` run op by op compiled its loop again at every
  fit (0.7 s), now a second fit of the same shapes compiles nothing (tested). Together: one
  Levenberg-Marquardt step 30.5 -> 14 ms, the fit of the two runs with 4 starts 2.34 -> 0.91 s once
  compiled, 7.4 -> 5.5 s with compilation.
- **Tried, not kept** (ad hoc, one core, loads 3.5-4.5, one or two runs each): `jax.linearize` once
  and the linear map vmapped over the tangents (21 ms against 14 ms then: it stores and reads back
  the linearisation); the scan unrolled by 2, 5, 10 (the Jacobian 1.1x-2.8x slower); XLA:CPU's
  multi-output fusion (the Jacobian 1.4x-2.4x slower, the gradient 17x-38x); the friction's tanh kept as
  well, the state read with one split (`linalg.parts`), the plant's fields computed outside the loop
  (no change: XLA hoists them); the plant copied to each segment (the gradient 4.9x against 4.0x:
  its cotangent is then summed once, but every use of a parameter is a lane-wide operation); the
  angles read with a strided slice instead of a gather (the forward pass 1.4x slower). Where the
  gradient's remaining cost goes: each step's backward pass re-runs the step (one forward pass's
  worth) and then runs its transposed arithmetic, and the 9 parameters' cotangents are reduced over
  the 20 segments at every step.
"""
