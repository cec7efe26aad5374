"""The few lines of explanation beside each view: HTML, formulas included.

The formulas are plain HTML (italic symbols, sub- and superscripts, Unicode): they live
in the view's own Bokeh layout (a ``Div``), so they render wherever the view does and
cost the server nothing beyond the text (a KaTeX pane per view cost 4.5 ms of server
CPU per page open, and KaTeX's stylesheet does not reach inside the components).
"""

from __future__ import annotations

#: the damped and undamped colours of the spectrum, the dip's red (muscle_core.figures)
_RED, _BLUE = "#d62728", "#1f5fbf"


def _v(name: str, sub: str = "", sup: str = "") -> str:
    """An italic symbol with optional (upright) subscript and superscript."""
    out = f"<i>{name}</i>"
    if sub:
        out += f"<sub>{sub}</sub>"
    if sup:
        out += f"<sup>{sup}</sup>"
    return out


_LAM, _CHI, _EPS = "λ", _v("χ", "BM"), "<i>ε̇</i>"
_DFDL = "∂<i>F</i>/∂<i>λ</i>"

FORCE_LENGTH = f"""
Each segment pulls with
{_v("F")} = {_v("F", "0")}{{(1 &minus; {_CHI})[{_v("a")} {_v("F", "A")}(<i>{_LAM}</i>)
{_v("F", "V")}({_EPS}) + {_v("F", "P")}(<i>{_LAM}</i>)] + {_CHI} {_v("F", "NH")}(<i>{_LAM}</i>)}}.
At rest ({_EPS} = 0) the uniform stretch {_v("λ", "M")} is stable where the total curve
rises, {_DFDL}({_v("λ", "M")}, 0) &gt; 0, and unstable in the
<span style="color:{_RED}">dip</span>, where it falls.
Base material with {_CHI} ≥ {_v("χ", "crit")} lifts the part of the dip above
<i>λ</i> = 1; below <i>λ</i> = 1, {_v("F", "NH")} = 0 and no {_CHI} can help (grey).
"""

SPECTRUM = f"""
Linearised about {_v("λ", "i")} = {_v("λ", "M")}, mode <i>k</i> obeys
{_v("m", "i")}<i>ω</i><sup>2</sup> + {_v("μ", "k")}(<i>c</i>/{_v("l", "s")})<i>ω</i> +
{_v("μ", "k")}(<i>K</i>/{_v("l", "s")}) = 0,
{_v("μ", "k")} = 4 sin<sup>2</sup>(<i>kπ</i>/2<i>N</i>),
with stiffness <i>K</i> = {_DFDL} and damping <i>c</i> = (∂<i>F</i>/∂{_EPS})/{_v("ε̇", "0")}
(<span style="color:{_BLUE}">blue</span>). The paper drops <i>c</i>:
{_v("ω", "k")} = ±2 sin(<i>kπ</i>/2<i>N</i>)
√(&minus;(<i>N</i> &minus; 1)<i>K</i>/({_v("l", "s")}<i>m</i>))
(orange): right sign, wrong time scale. A root with Re <i>ω</i> &gt; 0
(<span style="color:{_RED}">red</span> half-plane) grows; the axes are signed-log so that
10<sup>&minus;1</sup> and 10<sup>9</sup> 1/s fit together.
"""

CHAIN = f"""
<i>N</i> segments in series between two fixed ends, Σ{_v("l", "i")} = {_v("λ", "M")}
{_v("L", "opt")}, with point masses {_v("m", "i")} = <i>m</i>/(<i>N</i> &minus; 1) between them.
The run starts from {_v("u", "i")}(0) = {_v("η", "i")} {_v("l", "s")},
{_v("η", "i")} &sim; <i>U</i>[&minus;<i>a</i>, <i>a</i>] (the seed fixes <i>η</i>).
Colour is each segment's stretch {_v("λ", "i")}; press play to watch it evolve.
"""

TRAJECTORIES = f"""
The stretch of every segment (as the paper's Fig. 3), from
{_v("m", "i")}{_v("ü", "i")} = <i>F</i>({_v("λ", "i+1")}, {_v("ε̇", "i+1")}) &minus;
<i>F</i>({_v("λ", "i")}, {_v("ε̇", "i")}). Off the dip the spread dies out. On it, the segments
split into two groups, one on each side of the dip, that pull with the same force: the
descending-limb instability. The dashed line is the player's time; with many segments,
a representative subset of lines is drawn and the band holds them all.
"""

STATUS = f"""
Linear theory: the largest Re <i>ω</i> of the damped spectrum. Measured: the slope of
log of the spread of the {_v("λ", "i")} while it is still small. A run <i>splits</i> once the
spread has grown 10-fold.
Re<sub>MSK</sub> = {_v("&rho;", "0")}{_v("L", "opt", "2")}{_v("ε̇", "0", "2")}/{_v("&sigma;", "0")}
compares inertia with viscous forces: it is small, so the chain is heavily overdamped.
A force-velocity curve with a kink at {_EPS} = 0 (thelen2003) damps each segment by the
slope of its own side: the rate lies between the two one-sided spectra (every segment
shortening, every one lengthening), and the chain's converged rate is shown.
"""

PAPER = f"""
<b>The paper's figures</b>, recomputed with the current curve family, <i>N</i>, seed and run
length. Fig. 3: Hill only at {_v("λ", "M")} = 0.85, 1.15, 1.45. Fig. 6: the same with
{_CHI} = 0.0015. Fig. 7: {_v("λ", "M")} = 1.15 for several {_CHI} around {_v("χ", "crit")};
Fig. 5b: the total curve for several {_CHI}.
"""

MAP = f"""
The linear growth rate max Re <i>ω</i> of the damped spectrum over {_v("λ", "M")} and {_CHI},
for the other settings as chosen (<span style="color:#c62828">red</span> grows,
<span style="color:{_BLUE}">blue</span> decays; signed-log colours). The black line is the
dip edge, (1 &minus; {_CHI}){_v("H")}&prime;(<i>λ</i>) + {_CHI}{_v("F", "NH")}&prime;(<i>λ</i>) = 0
with
<i>H</i> = <i>a</i>{_v("F", "A")}{_v("F", "V")}(0) + {_v("F", "P")}: below it the uniform
stretch is unstable, and above the dashed {_v("χ", "crit")} no dip is left on <i>λ</i> ≥ 1.
Grey: the dip below <i>λ</i> = 1, where {_v("F", "NH")} = 0 and no {_CHI} helps. Purple: the
published fit has {_v("F", "A")}(<i>λ</i>) &lt; 0 there, so ∂<i>F</i>/∂{_EPS} &lt; 0, the
damping is negative and the chain is unstable although the curve rises (an artefact of
the fit at the ends of its domain). The yellow dot is the current setting; click anywhere
to move it.
"""

PROTOCOLS = f"""
A protocol prescribes the whole-muscle stretch {_v("λ", "M")}(<i>t</i>) (the moving end of
the chain) and the activation <i>a</i>(<i>t</i>). Segment <i>i</i> has its own strength
{_v("s", "i")} = {_v("F", "0,i")}/{_v("F", "0")} and optimal-length scale {_v("r", "i")},
drawn with the given coefficients of variation (the seed fixes the draw). The titin
element adds <i>a</i> {_v("k", "T")}(<i>λ</i> &minus; <i>λ</i>*)/<i>r</i> to each segment's
force, <i>λ</i>* its stretch when activation rose (Rode et al. 2009). The relaxed muscle starts
at rest (Segments start: rest): where the passive force is taut, segments of different
optimal lengths start at one <i>λ</i>/{_v("r", "i")}. "uniform" starts them all at
{_v("λ", "M")}(0), which is not at rest.
The muscle is the one of the other tabs (curves, {_CHI}, activation level, …).
"""

PROTOCOL_FORCE = f"""
The force on the moving end, {_v("F", "N")}(<i>t</i>), as a motor measures it. For a protocol
that ends in an active hold after a length change, the isometric run at the final length
with the same activation (blue) gives the residual force enhancement at <i>t</i>_end
(Campbell et al. 2011).
"""

PROTOCOL_COV = """
Standard deviation over mean of the segment lengths, in %, at each time (Heidlauf et al.
2017, Fig. 10): it grows where the segments part on the dip, and stays bounded with a
stiff enough titin element.
"""

PROTOCOL_TRAJECTORIES = f"""
Every segment's stretch {_v("λ", "i")}(<i>t</i>), coloured by its final stretch (8 groups),
and {_v("λ", "M")}(<i>t</i>) dashed.
"""

PROTOCOL_TITIN = f"""
The linear growth rate of the uniform chain with titin bound at {_v("λ", "M")}, over
{_v("λ", "M")} and {_v("k", "T")} (closed form; red grows, blue decays). Above the black line,
{_v("k", "T")} &gt; &minus;{_DFDL}/(<i>a</i>{_v("F", "0")}) (T2), the chain is stable; the
yellow dot is the {_v("k", "T")} that stabilises this protocol's final {_v("λ", "M")}.
"""
