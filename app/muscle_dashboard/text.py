"""The few lines of explanation beside each view (HTML with KaTeX math, $...$)."""

from __future__ import annotations

FORCE_LENGTH = r"""
<b>(a) Force-length.</b> Each segment pulls with
$F = F_0\{(1-\chi_{BM})[a\,F_A(\lambda)F_V(\dot\varepsilon) + F_P(\lambda)]
+ \chi_{BM}F_{NH}(\lambda)\}$.
At rest ($\dot\varepsilon = 0$) the uniform stretch $\lambda_M$ is stable where the total curve
rises, $\partial F/\partial\lambda\,(\lambda_M, 0) > 0$, and unstable in the
<span style="color:#d62728">dip</span>, where it falls.
Base material with $\chi_{BM} \ge \chi_{crit}$ lifts the part of the dip above $\lambda = 1$;
below $\lambda = 1$, $F_{NH} = 0$ and no $\chi_{BM}$ can help (grey).
"""

SPECTRUM = r"""
<b>(b) Eigenvalues.</b> Linearised about $\lambda_i = \lambda_M$, mode $k$ obeys
$m_i\omega^2 + \mu_k \tfrac{c}{l_s}\omega + \mu_k \tfrac{K}{l_s} = 0$,
$\mu_k = 4\sin^2\tfrac{k\pi}{2N}$, with stiffness $K = \partial F/\partial\lambda$ and damping
$c = \partial F/\partial\dot\varepsilon\,/\,\dot\varepsilon_0$ (blue).
The paper drops $c$:
$\omega_k = \pm 2\sin\tfrac{k\pi}{2N}\sqrt{-(N-1)K/(l_s m)}$ (orange): right sign, wrong
time scale. A root with $\mathrm{Re}\,\omega > 0$ (red half-plane) grows; axes are
signed-log so $10^{-1}$ and $10^{9}$ 1/s fit together.
"""

CHAIN = r"""
<b>(c) The chain.</b> $N$ segments in series between two fixed ends,
$\sum_i l_i = \lambda_M L_{opt}$, with point masses $m_i = m/(N-1)$ between them.
The run starts from $u_i(0) = \eta_i\, l_s$, $\eta_i \sim U[-a, a]$ (the seed fixes $\eta$).
Colour is each segment's stretch $\lambda_i$; press play to watch it evolve.
"""

TRAJECTORIES = r"""
<b>(d) Stretch of every segment</b> (as the paper's Fig. 3), from
$m_i\ddot u_i = F(\lambda_{i+1},\dot\varepsilon_{i+1}) - F(\lambda_i,\dot\varepsilon_i)$.
Off the dip the spread dies out. On it, the segments split into two groups, one on each
side of the dip, that pull with the same force: the descending-limb instability.
The dashed line is the player's time.
"""

STATUS = r"""
<b>(e) Verdict.</b> Linear theory: the largest $\mathrm{Re}\,\omega$ of the damped spectrum.
Measured: the slope of $\log$ of the spread of the $\lambda_i$ while it is still small.
A run <i>splits</i> once the spread has grown 10-fold.
$\mathrm{Re}_{MSK} = \rho_0 L_{opt}^2\dot\varepsilon_0^2/\sigma_0$ compares inertia with
viscous forces: it is small, so the chain is heavily overdamped.
"""

PAPER = r"""
<b>The paper's figures</b>, recomputed with the current curve family, $N$, seed and run
length. Fig. 3: Hill only at $\lambda_M$ = 0.85, 1.15, 1.45. Fig. 6: the same with
$\chi_{BM}$ = 0.0015. Fig. 7: $\lambda_M$ = 1.15 for several $\chi_{BM}$ around
$\chi_{crit}$; Fig. 5b: the total curve for several $\chi_{BM}$.
"""

MAP = r"""
<b>(f) Stability map.</b> The linear growth rate $\max\mathrm{Re}\,\omega$ of the damped
spectrum over $\lambda_M$ and $\chi_{BM}$, for the other settings as chosen
(<span style="color:#c62828">red</span> grows, <span style="color:#1f5fbf">blue</span>
decays; signed-log colours). The black line is the dip edge,
$(1-\chi_{BM})H'(\lambda) + \chi_{BM}F_{NH}'(\lambda) = 0$ with $H = aF_A F_V(0) + F_P$:
below it the uniform stretch is unstable, and above the dashed
$\chi_{crit}$ no dip is left on $\lambda \ge 1$. Grey: the dip below $\lambda = 1$,
where $F_{NH} = 0$ and no $\chi_{BM}$ helps. Purple: the published fit has
$F_A(\lambda) < 0$ there, so $\partial F/\partial\dot\varepsilon < 0$, the damping is
negative and the chain is unstable although the curve rises (an artefact of the fit at
the ends of its domain). The yellow dot is the current setting; click anywhere to move it.
"""
