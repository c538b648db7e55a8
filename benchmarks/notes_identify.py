"""The prose of BENCHMARKS.md's identification section (``benchmarks.report_identify``)."""

IDENTIFY = """\
What a Levenberg-Marquardt iteration of `identify` costs against its forward pass, and which line
applies (the tables below are rendered from `benchmarks/results_identify.json`, one run of
`python -m benchmarks.identify_cost` on the idle 2-core machine, load average 0.7-1.3,
2 processes per code; the CPU seconds of the process are the figure other jobs inflate least, and the
figures of a process are timed in interleaved rounds so that a change of load moves them alike). The
runs of the same two codes on the loaded machine gave the same picture: at a load of 3.4-4.7 the
gradient 4.08x before, 3.28x after (2.8x-3.7x in each process against 3.9x-4.4x); at 4.5-5.4 4.01x,
4.16x before, 3.08x, 3.09x after (the forward pass 0.82 -> 0.39 ms, the gradient 3.29 -> 1.21 ms); at
7.6-8.2, with other jobs on both cores, 4.07x, 3.71x before, 3.18x, 3.14x after.

- **Which measure the 4x line applies to.** The line is reverse mode's cheap-gradient bound: the
  gradient of one scalar in any number of unknowns for a few times the scalar's cost. In the
  identifier it applies to the gradient of the cost 0.5 |r|^2 in all 89 unknowns (first row of the
  targets: **3.99x -> 3.09x** idle, 3.03x-3.09x in each process against 3.99x-4.12x before; from 12.5x at
  12ba8d3, two steps back). The iteration itself takes no gradient: it needs the Jacobian of 20,001
  residuals in 89 unknowns, by reverse mode one backward pass per residual, by forward mode one
  tangent per column. Forward mode it is, and as each segment depends on the plant and on its own 4
  states only, 13 tangents carry all 89 columns; a Jacobian of n columns costs up to n tangents, so
  the line applies per column (second row: 1.54x of a forward pass per column, met; it was 0.82x
  of a forward pass twice as long: the linearisation itself 9.96 -> 8.78 ms). The whole
  linearisation (third row) has no constant line: it grows with the tangents, and its ratio doubled
  here only because its denominator halved.
- **What changed** (`furuta_jax/identify/model.py`, `shooting._states`; the fit's combinations and
  friction are the same to 1.1e-13 relative, their standard errors to 3.2e-13, the same 6 steps):
  (1) a segment's state goes through the time loop as 4 values (vmapped over the segments: 4
  arrays of one lane per segment) instead of a (4,) vector (an (S, 4) array whose components are
  strided lanes, stacked and indexed at every stage): the forward pass 0.93 -> 0.44 ms; (2) the
  equations of motion are written in the combinations (D11 = a + d sin^2, D12 = b cos, D22 = c,
  gravity e sin; `model._rates`) instead of through the fields, where every use of a parameter was a
  product of fields; the same values to rounding, tested against the matrix form of the plant; (3)
  the plant is copied to every segment before the `vmap`: reverse mode then accumulates its
  cotangent per lane through the backward loop and sums over the segments once, after it (with a
  shared plant every use of a parameter in every stage ended in a sum over the segments; ad hoc,
  the gradient 3.5x-4.1x shared against 3.3x-3.5x copied; before (1) and (2), copying was the
  slower one, 4.9x against 4.0x); (4) each RK4 step is a `jax.checkpoint` that keeps nothing
  (`nothing_saveable`; `prevent_cse=False`, as inside a loop the re-run cannot be merged with the
  forward): keeping its sines and cosines, the choice of the previous step, now costs more than
  recomputing them (ad hoc, 4.0x against 3.3x), storing every intermediate (no checkpoint, or
  `everything_saveable`) 11.3x-11.4x. Together: the gradient 3.81 -> 1.44 ms, one
  Levenberg-Marquardt step 13.5 -> 10.8 ms, the gradient's temporaries 1.9 -> 1.0 MB. The fit's wall
  times (1.24 -> 1.27 s compiled, 8.3 -> 10.7 s with compilation) are within the load's spread: over
  the 6 processes of the run 1.24-2.29 s and 8.3-19 s, whichever code. The benchmark itself: the
  forward pass is now timed until its values are ready on the device, like the gradient (it was
  timed with the copy to NumPy, a few percent more), and the figures in interleaved rounds over
  alternating processes (one process per code, least of 9 calls each, gave ratios 3.9x-4.3x for the
  same code before).
- **Tried, not kept** (ad hoc, one core, alternating rounds in one process, loads 1.5-4.8):
  `prevent_cse=False` alone on the old form (4.09x against 4.31x: within the noise); saving the
  stages' sines and cosines or everything (above); a checkpoint per 10 or 50 steps instead of per
  step, nothing saved inside (6.6x-6.9x: the chunk's re-run stores its intermediates), or both
  nested (3.9x); the scan unrolled by 2 (4.4x against 3.5x); only the angles carried out of the loop
  (no change); XLA:CPU's multi-output fusion for the gradient's program (37x against 3.1x: as
  before); `optimization_barrier` on the stages' sines and cosines (3.8x against 3.2x), on their
  outputs or the mass matrix's terms (no change, or 3.6x); 1 / det once and two products for the two
  divisions (the forward pass 3x slower: the reciprocal is fused into each consumer); tanh(w *
  (1 / eps)) for tanh(w / eps) (3.65x against 3.3x); the plant shared by the segments in the
  Jacobian's program only (no change: 8.3 against 8.5 ms). Where the gradient's remaining cost goes:
  its backward loop has 85 kernels per step against the forward's 21 and about 3.8x its arithmetic:
  the re-run of the step, its transposed arithmetic, and values shared by several kernels
  recomputed in each (XLA:CPU without multi-output fusion).
- **Earlier** (12ba8d3 -> 9af54d4, measured then at loads 3.5-3.9): the Jacobian with its residuals
  (`shooting.value_and_jacfwd`: one `jax.jvp` per column of the identity, vmapped, the primal run
  once); the 13 tangents carried through all segments at once (a tangent of state i moves state i
  of every segment); the normal equations' blocks J^T J and J^T r formed in the same compiled
  program (the 2 MB Jacobian no longer copied to NumPy); the trial step's cost one compiled program
  (1.66x -> 1.11x a forward pass); the simulator's vectorised sin and cos
  (`furuta_jax._internal.linalg.sincos`; XLA:CPU's float64 ones run one element at a time): the
  forward pass 1.67 -> 0.93 ms; each RK4 step checkpointed keeping its sines and cosines (the
  gradient 20.9 -> 3.9 ms); the summary's segment states one compiled program (a second fit of the
  same shapes compiles nothing, tested). One step 30.5 -> 14 ms, the fit 2.34 -> 0.91 s compiled.
  Tried then, not kept: `jax.linearize` once and the linear map vmapped over the tangents (21
  against 14 ms: it stores and reads back the linearisation); the scan unrolled by 2, 5, 10 (the
  Jacobian 1.1x-2.8x slower); the friction's tanh kept as well, the plant's fields outside the loop
  (no change: XLA hoists them); the angles read with a strided slice instead of a gather (the
  forward pass 1.4x slower).
"""
