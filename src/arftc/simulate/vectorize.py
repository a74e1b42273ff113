"""SX functions as lane-vectorised C: one evaluation computes ``LANES`` independent inputs.

CasADi's own code generation evaluates one input per call, so N runs cost N calls of
scalar code. :func:`lane_kernel` walks an SX function's instruction list (its work
vector already register-allocated by CasADi) and emits the same straight-line code with
every work variable a vector of ``LANES`` doubles (GCC/Clang vector extensions), so each
operation is one SIMD instruction over the lanes and the compiler allocates registers
across the whole function. Arrays are laid out with the lane innermost
(``x[i * LANES + lane]``). The transcendental functions (``exp``, ``sin``, ``tanh``, ...)
are glibc's libmvec vector variants when the build defines ``ARFTC_MVEC4`` (4 lanes per
call, a one-lane build broadcasting), else libm's, lane by lane. Each lane computes the
same operations in the same order as every other lane, and every build calls the same
functions, so a lane's values depend neither on what the other lanes hold nor on the
build's lane count: a run gives the same bits alone or in a batch.
"""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["LANE_OPS", "MVEC_BINARY", "MVEC_UNARY", "PRELUDE", "lane_kernel", "supported"]

#: Functions taken from glibc's libmvec (its 4-lane AVX2 variants ``_ZGVdN4v_*``) when the
#: build defines ``ARFTC_MVEC4``, in every build, whatever its lane count (a one-lane build
#: broadcasts): so one-lane and many-lane builds give the same bits. The other functions
#: (sqrt, fabs, floor, ...) are exact or elementary and come from libm.
MVEC_UNARY = (
    "exp", "log", "sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh",
    "asinh", "acosh", "atanh", "erf",
)  # fmt: skip
MVEC_BINARY = ("pow", "atan2")
_EXACT = ("sqrt", "floor", "ceil", "fabs")
_UNARY = {
    "OP_ASSIGN": "{a}",
    "OP_NEG": "(-{a})",
    "OP_SQ": "({a}*{a})",
    "OP_TWICE": "({a}+{a})",
    "OP_INV": "(ONE/{a})",
    "OP_NOT": "TOD({a}==ZERO)",
    "OP_SIGN": "V1(casadi_sign, {a})",
    **{f"OP_{f.upper()}": f"M1({f}, {{a}})" for f in MVEC_UNARY},
    **{f"OP_{f.upper()}": f"V1({f}, {{a}})" for f in _EXACT},
}
_BINARY = {
    "OP_ADD": "({a}+{b})",
    "OP_SUB": "({a}-{b})",
    "OP_MUL": "({a}*{b})",
    "OP_DIV": "({a}/{b})",
    "OP_POW": "M2(pow, {a}, {b})",
    "OP_CONSTPOW": "M2(pow, {a}, {b})",
    "OP_LT": "TOD({a}<{b})",
    "OP_LE": "TOD({a}<={b})",
    "OP_EQ": "TOD({a}=={b})",
    "OP_NE": "TOD({a}!={b})",
    "OP_AND": "TOD(({a}!=ZERO)&({b}!=ZERO))",
    "OP_OR": "TOD(({a}!=ZERO)|({b}!=ZERO))",
    "OP_FMOD": "V2(fmod, {a}, {b})",
    "OP_COPYSIGN": "V2(copysign, {a}, {b})",
    "OP_IF_ELSE_ZERO": "SEL({a}!=ZERO, {b})",  # 0 where the condition is 0, even for b = nan
    "OP_FMIN": "V2(fmin, {a}, {b})",
    "OP_FMAX": "V2(fmax, {a}, {b})",
    "OP_ATAN2": "M2(atan2, {a}, {b})",
}
#: CasADi operation code -> C expression of the work vectors ``{a}`` and ``{b}``.
LANE_OPS: dict[int, tuple[int, str]] = {
    **{getattr(ca, k): (1, v) for k, v in _UNARY.items()},
    **{getattr(ca, k): (2, v) for k, v in _BINARY.items()},
}

_M1 = (
    "({ vd a_ = (a), r_; int c_, k_; for (c_ = 0; c_ < LANES; c_ += 4) { "
    "double i_[4], o_[4]; for (k_ = 0; k_ < 4; k_++) i_[k_] = a_[c_ + k_ < LANES ? c_ + k_ : c_]; "
    "_mm256_storeu_pd(o_, _ZGVdN4v_##f(_mm256_loadu_pd(i_))); "
    "for (k_ = 0; k_ < 4 && c_ + k_ < LANES; k_++) r_[c_ + k_] = o_[k_]; } r_; })"
)
_M2 = (
    "({ vd a_ = (a), b_ = (b), r_; int c_, k_; for (c_ = 0; c_ < LANES; c_ += 4) { "
    "double i_[4], j_[4], o_[4]; for (k_ = 0; k_ < 4; k_++) { int s_ = c_ + k_ < LANES ? c_ + k_ : c_; "
    "i_[k_] = a_[s_]; j_[k_] = b_[s_]; } "
    "_mm256_storeu_pd(o_, _ZGVdN4vv_##f(_mm256_loadu_pd(i_), _mm256_loadu_pd(j_))); "
    "for (k_ = 0; k_ < 4 && c_ + k_ < LANES; k_++) r_[c_ + k_] = o_[k_]; } r_; })"
)
#: The vector type and its helpers (``LANES`` is a macro of the including source, which
#: includes math.h and string.h first).
PRELUDE = "\n".join(
    [
        "typedef double vd __attribute__((vector_size(LANES * 8)));",
        "typedef long long vl __attribute__((vector_size(LANES * 8)));",
        "#define ZERO ((vd){0})",
        "static inline vd BCAST(double c) { vd r; int j; for (j = 0; j < LANES; j++) r[j] = c; return r; }",
        "#define ONE BCAST(1.0)",
        "static inline vd LOAD(const double *p) { vd r; memcpy(&r, p, sizeof r); return r; }",
        "static inline void STORE(double *p, vd v) { memcpy(p, &v, sizeof v); }",
        "/* comparisons give lane masks of all ones (true) or zeros: as 1.0 / 0.0, and a select */",
        "static inline vd TOD(vl m) { return (vd)(m & (vl)ONE); }",
        "static inline vd SEL(vl m, vd b) { return (vd)(m & (vl)b); }",
        "static inline double casadi_sign(double x) { return x < 0 ? -1. : x > 0 ? 1. : x; }",
        "#define V1(f, a) ({ vd a_ = (a), r_; int j_; "
        "for (j_ = 0; j_ < LANES; j_++) r_[j_] = f(a_[j_]); r_; })",
        "#define V2(f, a, b) ({ vd a_ = (a), b_ = (b), r_; int j_; "
        "for (j_ = 0; j_ < LANES; j_++) r_[j_] = f(a_[j_], b_[j_]); r_; })",
        "#ifdef ARFTC_MVEC4",
        "#include <immintrin.h>",
        *[f"extern __m256d _ZGVdN4v_{f}(__m256d);" for f in MVEC_UNARY],
        *[f"extern __m256d _ZGVdN4vv_{f}(__m256d, __m256d);" for f in MVEC_BINARY],
        f"#define M1(f, a) {_M1}",
        f"#define M2(f, a, b) {_M2}",
        "#else",
        "#define M1(f, a) V1(f, a)",
        "#define M2(f, a, b) V2(f, a, b)",
        "#endif",
    ]
)


def supported(fn: ca.Function) -> str | None:
    """Why ``fn`` cannot be vectorised over lanes, or None if it can.

    Only SX functions with dense inputs and outputs made of the operations in
    :data:`LANE_OPS` can (the closed-loop right-hand side and signal functions are).
    """
    if not fn.is_a("SXFunction"):
        return f"{fn.name()} is a {fn.class_name()}, not an SX function"
    for i in range(fn.n_in()):
        if not fn.sparsity_in(i).is_dense():
            return f"input {fn.name_in(i)} of {fn.name()} is sparse"
    plain = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        if op not in LANE_OPS and op not in plain:
            return f"{fn.name()} uses operation {op}, which has no lane form"
    return None


def _const(v: float) -> str:
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return float(v).hex()  # exact


def lane_kernel(fn: ca.Function, name: str) -> str:
    """C source of ``static void NAME(const double *const *arg, double *const *res)``.

    ``arg[i]`` holds input ``i`` as ``nnz x LANES`` values and ``res[i]`` receives output
    ``i`` likewise (lane innermost; output entries that are structural zeros are set to
    zero). ``LANES`` is a macro, and :data:`PRELUDE` must precede the function.

    Raises
    ------
    NotImplementedError
        If :func:`supported` says why ``fn`` cannot be vectorised.
    """
    why = supported(fn)
    if why is not None:
        raise NotImplementedError(why)
    body = [f"  vd {', '.join(f'w{i}' for i in range(max(1, fn.sz_w())))};"]
    for i in range(fn.n_out()):
        nnz = fn.sparsity_out(i).nnz()  # entries no instruction writes stay zero
        body.append(f"  memset(res[{i}], 0, sizeof(double) * {nnz} * LANES);")
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            stmt = f"w{outs[0]} = LOAD(arg[{ins[0]}] + {ins[1]}*LANES);"
        elif op == ca.OP_OUTPUT:
            stmt = f"STORE(res[{outs[0]}] + {outs[1]}*LANES, w{ins[0]});"
        elif op == ca.OP_CONST:
            stmt = f"w{outs[0]} = BCAST({_const(fn.instruction_constant(k))});"
        else:
            arity, form = LANE_OPS[op]
            b = f"w{ins[1]}" if arity == 2 else ""
            stmt = f"w{outs[0]} = {form.format(a=f'w{ins[0]}', b=b)};"
        body.append("  " + stmt)
    head = f"static void {name}(const double *const *arg, double *const *res) {{"
    return "\n".join([head, *body, "}"])
