"""The numbers in words, as the tables print them: ranges of ratios, thresholds, fleets, the
replicate spread, lists; and the bold question before an answer. A ratio in percent is
``analysis.metrics.percent``, as in every table."""

from __future__ import annotations

from analysis.metrics import percent
from analysis.studies.registry import STUDIES, label
from analysis.studies.sizing import missing


def range_text(lo: float, hi: float) -> str:
    """A min–max range of ratios as the tables print it: '0.00–7.14 %'."""
    return f"{percent(lo, '')}–{percent(hi)}"


def tpct(threshold: float) -> str:
    """A threshold in words: 0.01 -> '1 %'."""
    return f"{100 * threshold:g} %"


def num(value: float) -> str:
    return "n/a" if missing(value) else f"{value:g}"


def fleet_text(n, largest: int, unit: str = " robots") -> str:
    """A smallest fleet in words: '10 robots', or 'none up to 34' when it is missing."""
    return f"none up to {largest}" if missing(n) else f"{int(n)}{unit}"


def spread_text(row, threshold: float) -> str:
    """The replicate spread of a sizing row: '6–10', '6–>34' (some replicates never reach it) or
    'none up to 34' (no replicate does)."""
    lab = label(threshold)
    lo, hi, largest = row[f"rep_min_{lab}"], row[f"rep_max_{lab}"], int(row["largest_fleet"])
    if missing(lo):
        return f"none up to {largest}"
    if missing(hi):
        return f"{int(lo)}–>{largest}"
    return str(int(lo)) if int(lo) == int(hi) else f"{int(lo)}–{int(hi)}"


def spread_note(row, threshold: float) -> str:
    """' (replicates 6–10)' after a smallest fleet; '' when no replicate reaches the threshold
    either (the fleet already reads 'none up to N')."""
    if missing(row[f"rep_min_{label(threshold)}"]):
        return ""
    return f" (replicates {spread_text(row, threshold)})"


def sizes_text(sizes: list[int]) -> str:
    """Consecutive fleet sizes of the table: '8', '8 and 16', '4–8'."""
    if len(sizes) == 1:
        return str(sizes[0])
    if len(sizes) == 2:
        return f"{sizes[0]} and {sizes[1]}"
    return f"{sizes[0]}–{sizes[-1]}"


def listing(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def ask(kind: str, paragraphs: list[str]) -> str:
    """The question in bold before the first paragraph of its answer, paragraphs apart."""
    paragraphs = [p for p in paragraphs if p]
    paragraphs[0] = f"**{STUDIES[kind].question}** {paragraphs[0]}"
    return "\n\n".join(paragraphs)
