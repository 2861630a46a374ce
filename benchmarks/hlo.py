"""Reading XLA's optimized HLO: op counts per computation, weighted by elements.

`op_counts(text)` counts every instruction of the module (fused computations
included, each once) by opcode, with the number of array elements it
produces; `loop_body_counts(text)` does the same for the computations reachable
from the body of the module's outer-most `while` (one step of a rollout's scan).
With batch B, the element counts over B are per-robot counts.
"""

from __future__ import annotations

import math
import re
from collections import Counter

TRANSCENDENTAL = (
    "sine",
    "cosine",
    "atan2",
    "sqrt",
    "rsqrt",
    "exponential",
    "log",
    "power",
    "tan",
    "tanh",
    "divide",
)
_HEADER = re.compile(r"^(?:ENTRY )?%?([\w.\-]+) \(.*\{$")
_INSTRUCTION = re.compile(
    r"^\s+(?:ROOT )?%?[\w.\-]+ = (\(?[a-z0-9]+\[[^\]]*\][^ ]*|\([^=]*?\)) ([a-z0-9\-]+)\("
)
_SHAPE = re.compile(r"[a-z0-9]+\[([\d,]*)\]")
_CALLS = re.compile(
    r"(?:calls|body|condition|to_apply|branch_computations)=\{?%?([\w.\-]+(?:, %?[\w.\-]+)*)\}?"
)


def computations(text: str) -> dict[str, list[str]]:
    """Instruction lines of each computation of an HLO module text."""
    result, current = {}, None
    for line in text.splitlines():
        header = _HEADER.match(line)
        if header and not line.startswith(" "):
            current = header.group(1)
            result[current] = []
        elif current is not None and line.startswith("  "):
            result[current].append(line)
    return result


def _elements(shape: str) -> int:
    dims = _SHAPE.findall(shape)
    if not dims:
        return 1
    return sum(math.prod(int(d) for d in group.split(",") if d) for group in dims)


def _count(lines) -> tuple[Counter, Counter]:
    ops, elements = Counter(), Counter()
    for line in lines:
        match = _INSTRUCTION.match(line)
        if match:
            shape, opcode = match.groups()
            ops[opcode] += 1
            elements[opcode] += _elements(shape)
    return ops, elements


def op_counts(text: str) -> dict:
    """`{"ops": {opcode: instructions}, "elements": {opcode: elements produced}}`."""
    ops, elements = _count(line for lines in computations(text).values() for line in lines)
    return dict(ops=dict(ops.most_common()), elements=dict(elements.most_common()))


def _reachable(comps: dict[str, list[str]], root: str) -> list[str]:
    seen, stack = [], [root]
    while stack:
        name = stack.pop()
        if name in seen or name not in comps:
            continue
        seen.append(name)
        for line in comps[name]:
            for group in _CALLS.findall(line):
                stack.extend(n.strip().lstrip("%") for n in group.split(","))
    return seen


def loop_body_counts(text: str) -> dict:
    """Op counts of the largest `while` body (and what it calls): one step of a scan.

    Also returns `kernels`: the fusions and unfused non-trivial instructions the
    body runs per iteration (each a separate loop over the batch on CPU).
    """
    comps = computations(text)
    bodies = []
    for lines in comps.values():
        for line in lines:
            if " while(" in line:
                match = re.search(r"body=%?([\w.\-]+)", line)
                if match:
                    bodies.append(match.group(1))
    if not bodies:
        return dict(ops={}, elements={}, kernels=0)
    body = max(bodies, key=lambda b: len(_reachable(comps, b)))
    names = _reachable(comps, body)
    ops, elements = _count(line for name in names for line in comps[name])
    trivial = {"parameter", "get-tuple-element", "tuple", "bitcast", "constant"}
    body_ops, _ = _count(comps[body])
    kernels = sum(n for op, n in body_ops.items() if op not in trivial)
    return dict(
        ops=dict(ops.most_common()),
        elements=dict(elements.most_common()),
        kernels=kernels,
        body=body,
    )


def transcendentals(counts: dict, batch: int) -> dict[str, float]:
    """Per-robot elements of each transcendental opcode (and divide) in `counts`."""
    return {
        op: counts["elements"].get(op, 0) / batch
        for op in TRANSCENDENTAL
        if counts["elements"].get(op, 0)
    }
