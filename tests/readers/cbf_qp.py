"""Recomputes, case by case, the per-agent safety filter that agent::safety runs, with CVXPY
from the physical inputs alone, and compares its answers: the control barrier function QP of
Wang, Ames & Egerstedt 2017 ("Safety barrier certificates for collision-free multirobot
systems"), double integrators with acceleration bounded in each component.

    target/venv/bin/python tests/readers/cbf_qp.py < cases.jsonl

A case is one JSON object a line: dim, delta (the acceleration bound), radius, gain (the
barrier's gamma), gamma_hat (the leader's acceleration bound, in each component), dt, u_law
(the formation law's answer), v (own velocity), sensed ([{id, dp, dv}], each the other
vehicle's position and velocity minus the own; id 0 is the leader, who never yields), and the
filter's u and outcome ("law", "filtered" or "fallback"). No constraint row is read from the
case: each is built here, from dp and dv, with Ds = 2 radius, dP = -dp, dV = -dv, d = |dP|,
s = d - Ds, c = dP.dV:

    h   = sqrt(2 A s) + c / d
    b   = gain h^3 d + |dV|^2 - c^2 / d^2 + A c / sqrt(2 A s)
    row   dp . u <= b / 2                              a follower, A = 2 delta
          dp . u <= b - gamma_hat |dP|_1               the leader, A = delta - gamma_hat

Closer than Ds (s <= 0) a pair that is closing (c < 0), or at the same point, has no safe answer, one that is opening
(c > 0) gives no row, and one that is neither keeps b = |dV|^2; A <= 0 has no safe answer
either. With the box -delta <= u_k <= delta:

- no safe answer: the outcome must be "fallback", the strongest braking within the box
  along a straight line, u_k = -v_k / max|v| * delta, or on the tick that would stop or
  reverse a component -v_k / dt clipped (to 1e-12 relative);
- sat(u_law) (clipped to the box) meets every row: "law", and u is u_law, bit for bit;
- else, if some u in the box meets every row (the LP of the largest slack t any u in the box
  can leave every unit row and box face: t > 0), the QP  min |u - target|^2  over the rows and
  the box: "filtered", max |u - u_cvxpy| <= 1e-6, and u meets every row and the box to 1e-7.
  The target is u_law plus, for every pair outside Ds and closing (c < 0) whose row sat(u_law)
  breaks, 0.5 delta to the right of dp in the x-y plane (dp turned by -90 degrees: the
  right-hand rule that breaks a head-on deadlock);
- else (t < 0) no safe answer: "fallback", as above.

CVXPY solves the LP and the QP with HiGHS (simplex; active-set QP with its regularisation,
1e-7 by default, turned off; primal feasibility to 1e-10), not with Clarabel, which the Rust
side uses; where HiGHS gives no clean answer, with OSQP (eps 1e-10, polished), then SCS (eps
1e-12). On well-posed cases HiGHS's answer is an exact active-set solve's to 1e-12; the LP's t
has the right sign to 1e-10. Where an outcome's boundary is within rounding of the case
(sat(u_law) meets its rows to 1e-12 of their terms' size, or |t| <= 1e-9) either outcome is
taken, its own check still made.

Prints one JSON object {"cases", "law", "filtered", "fallback" (the filter's own outcomes,
counted), "max_diff" (max |u - u_cvxpy| over the filtered cases), "max_row_violation" (over
the filtered cases' rows and box; 0 when none exceeds)}; exits 1 with the reasons (at most 20
lines on stderr) when a check fails.
"""

import json
import math
import sys
import warnings

import cvxpy as cp
import numpy as np

QP_TOL = 1e-6  # |u - u_cvxpy|
RIGHT_HAND = 0.5  # agent::safety::RIGHT_HAND: the right-hand rule's push, a fraction of delta
ROW_TOL = 1e-7  # a row or the box, for the filter's u
FALLBACK_TOL = 1e-12  # relative, the braking answer
LAW_EDGE = 1e-12  # relative to a row's terms, where "law" and "filtered" are both right
SLACK_EDGE = 1e-9  # the best slack, where "filtered" and "fallback" are both right
MAX_LINES = 20


# In turn, until one answers cleanly: HiGHS's active-set QP with no regularisation (its default
# 1e-7 moves the answer by as much), then OSQP polished, then SCS, both at tight tolerances.
SOLVERS = [
    (cp.HIGHS, {"qp_regularization_value": 0.0, "primal_feasibility_tolerance": 1e-10}),
    (cp.OSQP, {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000, "polishing": True}),
    (cp.SCS, {"eps_abs": 1e-12, "eps_rel": 1e-12, "max_iters": 200000}),
]
CLEAN = (cp.OPTIMAL, cp.INFEASIBLE, cp.settings.INFEASIBLE_OR_UNBOUNDED)
SOLVED = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)
INFEASIBLE = (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE, cp.settings.INFEASIBLE_OR_UNBOUNDED)


def solve(problem):
    """CVXPY's status of the problem and the solver that gave it."""
    status, name = None, None
    for solver, opts in SOLVERS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                problem.solve(solver=solver, **opts)
            except cp.error.SolverError:
                status, name = "solver_error", solver
                continue
        status, name = problem.status, solver
        if status in CLEAN:
            break
    return status, name


def dot(a, b):
    """Left to right, as a plain sum of products."""
    acc = 0.0
    for x, y in zip(a, b):
        acc += x * y
    return acc


def rows(case):
    """([(a, rhs, size)] of the rows a . u <= rhs, None) or (None, why there is no safe answer).

    size is the sum of the magnitudes of the terms rhs is made of, for rounding."""
    delta, gain, gamma_hat = case["delta"], case["gain"], case["gamma_hat"]
    ds = 2.0 * case["radius"]
    out = []
    for e in case["sensed"]:
        dp = [float(x) for x in e["dp"]]
        dpos = [-x for x in dp]
        dvel = [-float(x) for x in e["dv"]]
        leader = e["id"] == 0
        a_cap = delta - gamma_hat if leader else 2.0 * delta
        if a_cap <= 0.0:
            return None, f"sensed id {e['id']}: braking capacity A = {a_cap} <= 0"
        d = math.sqrt(dot(dpos, dpos))
        if d == 0.0:
            return None, f"sensed id {e['id']}: at the same point"
        s = d - ds
        c = dot(dpos, dvel)
        vv = dot(dvel, dvel)
        if s > 0.0:
            root = math.sqrt(2.0 * a_cap * s)
            h = root + c / d
            terms = [gain * h ** 3 * d, vv, -c * c / (d * d), a_cap * c / root]
        elif c < 0.0:
            return None, f"sensed id {e['id']}: {d} m apart, inside Ds = {ds}, and closing (c = {c})"
        elif c > 0.0:
            continue
        else:
            terms = [vv]
        b = math.fsum(terms)
        size = math.fsum(abs(t) for t in terms)
        if leader:
            pull = gamma_hat * math.fsum(abs(x) for x in dpos)
            rhs, size = b - pull, size + pull
        else:
            rhs, size = b / 2.0, size / 2.0
        out.append((dp, rhs, size, s > 0.0 and c < 0.0))
    return out, None


def law_margin(rs, sat, delta):
    """min over the rows of rhs - a . sat(u_law), and the rounding edge of that row."""
    best = (math.inf, 0.0)
    for a, rhs, size, _ in rs:
        m = rhs - dot(a, sat)
        if m < best[0]:
            best = (m, LAW_EDGE * (1.0 + size + delta * math.fsum(abs(x) for x in a)))
    return best


def best_slack(rs, delta, dim):
    """The largest t that some u in the box leaves every (unit) row and box face, or None."""
    u, t = cp.Variable(dim), cp.Variable()
    cons = [u <= delta - t, u >= -delta + t]
    for a, rhs, _, _ in rs:
        n = math.sqrt(dot(a, a))
        if n > 0.0:
            cons.append(np.array(a) @ u / n + t <= rhs / n)
        elif rhs < 0.0:
            return -math.inf
    status, _ = solve(cp.Problem(cp.Maximize(t), cons))
    if status in INFEASIBLE:
        return -math.inf  # no u in the box meets the rows at all, whatever t
    return float(t.value) if status in SOLVED else None


def braking(case):
    """The strongest braking within the box along a straight line: every component at
    -v_k / max|v| * delta, and on the tick that would stop or reverse a component, the
    input that stops it (-v_k / dt, clipped)."""
    delta, dt, v = case["delta"], case["dt"], case["v"]
    vmax = max(abs(x) for x in v)
    if vmax == 0.0:
        return [0.0] * len(v)
    last = vmax <= delta * dt
    out = []
    for vk in v:
        if vk == 0.0:
            out.append(0.0)
            continue
        full = -(vk / vmax) * delta
        after = vk + full * dt
        if last or after == 0.0 or math.copysign(1.0, after) != math.copysign(1.0, vk):
            out.append(min(max(-vk / dt, -delta), delta))
        else:
            out.append(full)
    return out


def target(case, rs, sat):
    """The program's target: u_law plus, for every closing pair whose row sat(u_law) breaks,
    RIGHT_HAND delta to the right of dp in the x-y plane (dp turned by -90 degrees)."""
    t = list(case["u_law"])
    if case["dim"] < 2:
        return t
    for a, rhs, _size, closing in rs:
        if closing and dot(a, sat) > rhs:
            n = math.hypot(a[0], a[1])
            if n > 0.0:
                t[0] += RIGHT_HAND * case["delta"] * a[1] / n
                t[1] -= RIGHT_HAND * case["delta"] * a[0] / n
    return t


def same_bits(x, y):
    return x == y and math.copysign(1.0, x) == math.copysign(1.0, y)


def check(case):
    """(problems, |u - u_cvxpy| or None, row violation or None) of one case."""
    dim, delta = case["dim"], case["delta"]
    u_law, u, said = case["u_law"], case["u"], case["outcome"]
    for k in ("u_law", "v", "u"):
        if len(case[k]) != dim:
            return [f"{k} has {len(case[k])} components, dim is {dim}"], None, None
    for e in case["sensed"]:
        if len(e["dp"]) != dim or len(e["dv"]) != dim:
            return [f"sensed id {e['id']} is not of dim {dim}"], None, None
    if said not in ("law", "filtered", "fallback"):
        return [f"outcome {said!r} is none of law, filtered, fallback"], None, None

    def fallback_problems(why):
        want = braking(case)
        bad = [k for k in range(dim) if not abs(u[k] - want[k]) <= FALLBACK_TOL * max(1.0, abs(want[k]))]
        return [f"fallback ({why}): u {u}, strongest braking is {want}"] if bad else []

    rs, unsafe = rows(case)
    if rs is None:
        if said != "fallback":
            return [f"expected fallback ({unsafe}), the filter said {said}"], None, None
        return fallback_problems(unsafe), None, None

    sat = [min(max(x, -delta), delta) for x in u_law]
    margin, edge = law_margin(rs, sat, delta)
    allowed, slack = set(), None
    if margin > -edge:
        allowed.add("law")
    if margin < edge:
        # the QP's answer, or none: whether any u in the box meets the rows is the LP of the
        # best slack (HiGHS's simplex gets its sign right to 1e-10)
        slack = best_slack(rs, delta, dim)
        if slack is None:
            return ["CVXPY could not find the best slack of the rows"], None, None
        if slack > -SLACK_EDGE:
            allowed.add("filtered")
        if slack < SLACK_EDGE:
            allowed.add("fallback")
    if said not in allowed:
        expect = " or ".join(sorted(allowed))
        return [f"expected {expect} (law margin {margin}, best slack {slack}), the filter said {said}"], None, None
    if said == "law":
        if all(same_bits(x, y) for x, y in zip(u, u_law)):
            return [], None, None
        return [f"law: u {u} is not u_law {u_law}"], None, None
    if said == "fallback":
        return fallback_problems(f"best slack {slack}"), None, None
    # filtered
    x = cp.Variable(dim)
    cons = [x <= delta, x >= -delta]
    cons += [np.array(a) @ x <= rhs for a, rhs, _, _ in rs]
    goal = np.array(target(case, rs, sat))
    raw, solver = solve(cp.Problem(cp.Minimize(cp.sum_squares(x - goal)), cons))
    solved = raw in SOLVED and x.value is not None
    if not solved and slack > SLACK_EDGE:
        return [f"CVXPY could not solve the QP: {raw} ({solver}), best slack {slack}"], None, None
    problems = []
    viol = max([dot(a, u) - rhs for a, rhs, _, _ in rs] + [abs(uk) - delta for uk in u])
    if solved:
        diff = float(np.max(np.abs(np.array(u) - x.value)))
        if not diff <= QP_TOL:
            problems.append(f"filtered: u {u}, CVXPY's {x.value.tolist()} ({solver}), {diff} apart")
    else:
        diff = None  # on the edge of feasibility, no QP answer to compare: the rows only
    if not viol <= ROW_TOL:
        problems.append(f"filtered: u {u} leaves a row or the box by {viol}")
    return problems, diff, viol


def main():
    if len(sys.argv) > 1:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    found = {"cases": 0, "law": 0, "filtered": 0, "fallback": 0, "max_diff": 0.0, "max_row_violation": 0.0}
    problems = []
    for line_no, line in enumerate(sys.stdin, 1):
        if not line.strip():
            continue
        found["cases"] += 1
        try:
            case = json.loads(line)
            if case.get("outcome") in ("law", "filtered", "fallback"):
                found[case["outcome"]] += 1
            mine, diff, viol = check(case)
        except (ValueError, KeyError, TypeError) as e:
            mine, diff, viol = [f"not a case: {type(e).__name__} {e}"], None, None
        if diff is not None:
            found["max_diff"] = max(found["max_diff"], diff)
        if viol is not None:
            found["max_row_violation"] = max(found["max_row_violation"], viol)
        problems += [f"line {line_no}: {p}" for p in mine]
    if found["cases"] == 0:
        problems.append("no case on stdin")
    print(json.dumps(found))
    if problems:
        shown = problems if len(problems) <= MAX_LINES else problems[:MAX_LINES - 1]
        for p in shown:
            print(f"cbf_qp: {p}", file=sys.stderr)
        if len(shown) < len(problems):
            print(f"cbf_qp: and {len(problems) - len(shown)} more", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
