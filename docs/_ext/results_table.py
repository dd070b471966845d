"""The ``results-table`` directive: a results table rendered at build time from a committed study output.

A study writes its numbers to files (``summary.json``, a CSV, ``trials.parquet``, a sweep's ``summary.md``, the golden
file ``tests/golden.json``, ``cubecal bench``'s JSON lines); a page shows them through this directive, so that
rebuilding the site after a new study run shows the new numbers, and no number is typed twice. The directive's body is the table as the reader sees it, a Markdown pipe table whose cells are
Python format strings (``str.format``) over the data::

    ```{results-table} ../../assets/efficiency/efficiency.csv
    :index: camera, noise
    :pivot: estimator
    :labels: zivid-one-plus-m=Zivid; kinect360=Kinect
    | camera | noise | intersect: RMS / bound | model: RMS / bound |
    |---|---|---|---|
    | {camera!l} | {noise} | {intersect[ratio]:.3f} ± {intersect[ratio_se]:.3f} | {model[ratio]:.3f} |
    ```

The argument names one or more files, relative to the page (as its figures are), read by their suffix:

- ``.csv``: one record per row, numbers parsed (int, then float), everything else a string;
- ``.parquet``: one record per row (pyarrow);
- ``.jsonl``: one record per line, each line a JSON object (``cubecal bench`` prints ``{"name": ..., "value": ...,
  "unit": ..., ...}`` per figure);
- ``.json``: the whole object; ``:records: PATH`` picks a list of records (``table``) or iterates dictionaries
  (``coverage_by_factor.{factor}.{level}``: each ``{name}`` step iterates a dict's items, or a list's elements, and
  stores the key in the record as ``name``);
- ``.md``: the first pipe table of a sweep's ``summary.md``, one record per row keyed by the header's words, with the
  summary's fixed factors (``- camera: kinect360``) and its ``cell`` column's ``key=value`` pairs as fields; a number
  shows as the summary wrote it (``0.1390``) unless a format asks otherwise.

With several files, each record also has ``file``, its file's stem. Without records (a JSON file and no
``:records:``, or ``:by:``) every body row is rendered once over the whole object (``{coverage_95:.1p} %``); with records, the
header is rendered over the first file's object and every body row once per record.

Options:

- ``:key: PATH``: the data is the part of the JSON file at PATH (dotted steps: ``:key: study all`` in the golden file),
  or, with ``:key: NAME = PATH; ...``, an object of those parts under their names (``{zivid[rotation_error_deg]}``);
  a step the data lacks fails and says which, and what keys were there;
- ``:by: FIELD``: a table file's records as one object, each under its FIELD's value, so that a cell names the record
  it shows (``:by: name`` over bench lines: ``{trial_zivid_s[value]:.2f} s``); two records with the same value fail;
- ``:let: NAME = EXPR; ...``: values derived from the data, computed for each row (and once without records) and named
  in the cells like a field: EXPR is arithmetic (numbers, ``+ - * / **``, parentheses) over fields written as
  ``{field}`` and the lets above it (``:let: share = {touch_mm}**2 / parts``); a missing pivot or join record makes a
  let ``–``;
- ``:records: PATH``: see above; ``:join: NAME = PATH; ...`` adds to each record, as ``NAME``, the record of another
  path of the same JSON file with the same ``{keys}`` (``–`` in every cell when there is none);
- ``:filter: EXPR``: keep the records where EXPR holds: conditions ``KEY OP VALUE`` (OP one of ``== != < <= > >=
  in``; ``in`` takes a comma-separated list) joined by ``and``, alternatives joined by ``or``; numbers compare as
  numbers;
- ``:index: KEYS`` and ``:pivot: KEYS``: one row per distinct value of the index keys (in the data's order), whose
  context holds the first record's fields and, for each value of the pivot keys, that record (``{model[ratio]}``,
  ``{zivid-one-plus-m[5][rms_mm]}`` for two pivot keys); a pivot value no record has renders ``–`` in every cell;
- ``:labels: VALUE=LABEL; ...``: the words a value shows with the conversion ``!l`` (``{camera!l}``); a value not
  listed shows as it is.

Formats are Python's, plus ``p``: a fraction shown as a percentage without the sign (``{share:.1p} %`` shows 0.778 as
``77.8 %``). NaN and a missing pivot or join record show as ``–``. A key that is in no record is an error, so a renamed
column fails the build (``sphinx-build -W``) instead of leaving a blank cell; only a field whose first name ends in
``?`` (``{board-tsai 5 unseen_mm?:.3f}``) is one the data may lack, such as a method that gave no answer, and shows as
``–`` then. Every file read is a dependency of its page: an incremental build rebuilds the page when the file changes.

No maintained Sphinx extension does this: docutils' ``csv-table`` shows a CSV's cells verbatim (no column choice,
formats, filters, JSON or parquet); ``sphinxcontrib-datatemplates`` renders Jinja templates over JSON/CSV/YAML but has
no parquet or sweep-summary reader, gives CSV cells as strings, and Jinja's default renders a missing key as an empty
cell; it would also be a new pinned dependency.
"""

from __future__ import annotations

import ast
import csv
import json
import operator
import math
import re
import string
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

MISSING_TEXT = "–"


class TableDataError(ValueError):
    """A results table's file, options or template does not fit its data (the message says how)."""


# ---------------------------------------------------------------------------------------------------------- readers


def _number(text: str) -> Any:
    """``text`` as an int or a float where it is one, else unchanged."""
    t = text.strip()
    if re.fullmatch(r"[+-]?\d+", t):
        return int(t)
    if re.fullmatch(r"[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?|[+-]?(nan|inf)", t):
        return float(t)
    return t


class _Written(float):
    """A number of a Markdown summary that shows as written (``0.1390``) unless a format asks otherwise."""

    def __new__(cls, text: str):
        self = super().__new__(cls, text)
        self.text = text
        return self

    def __format__(self, spec: str) -> str:
        return self.text if not spec else super().__format__(spec)

    def __str__(self) -> str:
        return self.text


def _as_written(text: str) -> Any:
    value = _number(text)
    return _Written(text.strip()) if isinstance(value, float) else value


def _read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _read_parquet(path: Path) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _read_summary_md(path: Path) -> list[dict]:
    """The first pipe table of a sweep's ``summary.md``, with its fixed factors and its ``cell`` pairs as fields."""
    lines = path.read_text().splitlines()
    fixed = {}
    for line in lines:
        m = re.fullmatch(r"- ([\w.]+): (.*?)( \(default\))?", line)
        if m:
            fixed[m[1]] = _as_written(m[2])
    start = next((i for i, line in enumerate(lines) if line.startswith("|")), None)
    if start is None or start + 1 >= len(lines) or not re.fullmatch(r"\|[-|: ]+\|", lines[start + 1].strip()):
        raise TableDataError(f"{path.name} has no Markdown table")
    header = _cells(lines[start])
    records = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        row = dict(fixed)
        row.update(zip(header, (_as_written(c) for c in _cells(line)), strict=True))
        for pair in str(row.get("cell", "")).split(", "):
            if "=" in pair:
                key, value = pair.split("=", 1)
                row[key.strip()] = _as_written(value)
        records.append(row)
    return records


def _read_jsonl(path: Path) -> list[dict]:
    """One record per line of a JSON-lines file (``cubecal bench``'s output: ``{"name": ..., "value": ..., ...}``)."""
    records = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as e:
            raise TableDataError(f"{path.name} line {n} is not JSON ({e.msg})") from None
        if not isinstance(record, dict):
            raise TableDataError(f"{path.name} line {n} is a JSON {type(record).__name__}, not an object")
        records.append(record)
    return records


def load(path: Path) -> Any:
    """The data of one committed study output: a JSON value, or a list of records (dicts) for a table file."""
    if not path.is_file():
        raise TableDataError(f"no file {path}")
    suffix = path.suffix.lower()
    if suffix == ".json":
        return json.loads(path.read_text())
    if suffix == ".jsonl":
        return _read_jsonl(path)
    if suffix == ".csv":
        return _read_csv(path)
    if suffix == ".parquet":
        return _read_parquet(path)
    if suffix == ".md":
        return _read_summary_md(path)
    raise TableDataError(f"cannot read {path.name}: a results table reads .json, .jsonl, .csv, .parquet or a sweep's .md")


def records_at(data: Any, path: str) -> Iterator[tuple[dict, dict]]:
    """(keys, record) for each record at a dotted path of a JSON value; ``{name}`` steps iterate (see the module)."""

    def walk(node: Any, steps: list[str], keys: dict) -> Iterator[tuple[dict, dict]]:
        if not steps:
            if isinstance(node, list):  # a plain list of records at the end of the path
                for item in node:
                    yield keys, item
            else:
                yield keys, node
            return
        step, rest = steps[0], steps[1:]
        m = re.fullmatch(r"\{(\w+)\}", step)
        if m:
            items = node.items() if isinstance(node, dict) else enumerate(node)
            for key, child in items:
                yield from walk(child, rest, {**keys, m[1]: key})
        else:
            if not isinstance(node, dict) or step not in node:
                raise TableDataError(f"no key {step!r} on the records' path {path!r}")
            yield from walk(node[step], rest, keys)

    for keys, record in walk(data, [s for s in path.split(".") if s], {}):
        if not isinstance(record, dict):
            raise TableDataError(f"the records' path {path!r} leads to a {type(record).__name__}, not to records")
        yield keys, {**record, **keys}


# ---------------------------------------------------------------------------------------------------------- filters

_CONDITION = re.compile(r"\s*([\w.-]+)\s*(==|!=|<=|>=|<|>|\bin\b)\s*(.*?)\s*")


def _compare(left: Any, op: str, right: str) -> bool:
    if op == "in":
        return any(_compare(left, "==", r.strip()) for r in right.split(","))
    r = _number(right.strip("'\""))
    if isinstance(left, bool) or not isinstance(left, (int, float)) or not isinstance(r, (int, float)):
        left, r = str(left), str(r)
    return {"==": left == r, "!=": left != r, "<": left < r, "<=": left <= r, ">": left > r, ">=": left >= r}[op]


def parse_filter(expr: str):
    """A predicate on records from ``KEY OP VALUE and ... or ...`` (see the module)."""
    alternatives = []
    for alternative in re.split(r"\s+or\s+", expr.strip()):
        conditions = []
        for condition in re.split(r"\s+and\s+", alternative):
            m = _CONDITION.fullmatch(condition)
            if not m:
                raise TableDataError(f"filter condition {condition!r} is not KEY OP VALUE")
            conditions.append((m[1], m[2], m[3]))
        alternatives.append(conditions)

    def keep(record: dict) -> bool:
        for conditions in alternatives:
            for key, _, _ in conditions:
                if key not in record:
                    raise TableDataError(f"filter key {key!r} is in no record (keys: {', '.join(map(str, record))})")
            if all(_compare(record[key], op, value) for key, op, value in conditions):
                return True
        return False

    return keep


# ---------------------------------------------------------------------------------------------------------- formats


class _Missing:
    """A pivot value or join no record has: every field of it, and it itself, shows as ``–``."""

    def __getitem__(self, key: Any) -> _Missing:
        return self

    def __format__(self, spec: str) -> str:
        return MISSING_TEXT

    def __str__(self) -> str:
        return MISSING_TEXT


MISSING = _Missing()


class _Lookup(dict):
    """A pivot level: its values' records, looked up by value or by the value's text (``[5]`` and ``[0.5]`` alike)."""

    def __init__(self, items: dict, known: set):
        super().__init__(items)
        self.known = known  # every value this level takes anywhere in the table

    def __missing__(self, key: Any) -> Any:
        for k in self:
            if str(k) == str(key):
                return self[k]
        if key in self.known or str(key) in {str(k) for k in self.known}:
            return MISSING
        raise KeyError(key)


class _Formatter(string.Formatter):
    def __init__(self, labels: dict[str, str]):
        self.labels = labels

    def get_value(self, key: int | str, args: Any, kwargs: Any) -> Any:
        if isinstance(key, str) and key.endswith("?"):  # a figure the data may lack (a method that gave no answer)
            try:
                return kwargs[key[:-1]]
            except KeyError:
                return MISSING
        return kwargs[key]  # a number is a name here too (a pivot value: ``{4[rms_mm]}``), never a positional argument

    def convert_field(self, value: Any, conversion: str | None) -> Any:
        if conversion == "l":
            return self.labels.get(str(value), value)
        return super().convert_field(value, conversion)

    def format_field(self, value: Any, spec: str) -> str:
        if value is MISSING or (isinstance(value, float) and math.isnan(value)):
            return MISSING_TEXT
        if value is None:
            return MISSING_TEXT
        if spec.endswith("p"):
            return format(100 * value, spec[:-1] + "f")
        return format(value, spec)


def parse_labels(text: str) -> dict[str, str]:
    labels = {}
    for pair in (p for p in text.split(";") if p.strip()):
        if "=" not in pair:
            raise TableDataError(f"label {pair.strip()!r} is not VALUE=LABEL")
        value, label = pair.split("=", 1)
        labels[value.strip()] = label.strip()
    return labels


def _keys(text: str | None) -> list[str]:
    return [k.strip() for k in (text or "").split(",") if k.strip()]


# ---------------------------------------------------------------------------------------------------------- selection


def _at(data: Any, path: str) -> Any:
    node = data
    for step in (s.strip() for s in path.split(".") if s.strip()):
        if not isinstance(node, dict) or step not in node:
            there = ", ".join(map(str, node)) if isinstance(node, dict) else f"a {type(node).__name__}"
            raise TableDataError(f"no key {step!r} on the :key: path {path.strip()!r} (keys there: {there[:300]})")
        node = node[step]
    return node


def select_key(data: Any, spec: str) -> Any:
    """The part of a JSON value a ``:key:`` names: ``PATH`` (that value), or ``NAME = PATH; ...`` (an object of them)."""
    if not isinstance(data, dict):
        raise TableDataError(":key: picks a part of a JSON object")
    if "=" not in spec:
        return _at(data, spec)
    named = {}
    for part in (p for p in spec.split(";") if p.strip()):
        if "=" not in part:
            raise TableDataError(f"key {part.strip()!r} is not NAME = PATH (with several keys, each needs its name)")
        name, path = part.split("=", 1)
        named[name.strip()] = _at(data, path)
    return named


def records_by(data: Any, field: str) -> dict:
    """A table file's records as one object, each under its ``field``'s value (``:by: name``)."""
    if not isinstance(data, list):
        raise TableDataError(":by: needs records: a CSV, parquet, JSON-lines or summary.md file, or a JSON list")
    out: dict = {}
    for n, record in enumerate(data, 1):
        if not isinstance(record, dict) or field not in record:
            raise TableDataError(f"record {n} has no field {field!r} for :by:")
        if record[field] in out:
            raise TableDataError(f"two records have {field} {record[field]!r}; :by: needs one record per value")
        out[record[field]] = record
    return out


# ---------------------------------------------------------------------------------------------------------- lets

_LET_FIELD = re.compile(r"\{([^{}]+)\}")
_OPERATORS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
              ast.Pow: operator.pow, ast.USub: operator.neg, ast.UAdd: operator.pos}


def parse_lets(text: str) -> list[tuple[str, ast.expr, list[str]]]:
    """``NAME = EXPR; ...``: (name, expression, the ``{field}`` names it reads) for each derived value (see the module)."""
    lets = []
    for part in (p for p in text.split(";") if p.strip()):
        name, _, expr = part.partition("=")
        name = name.strip()
        if not re.fullmatch(r"[A-Za-z_]\w*", name) or not expr.strip():
            raise TableDataError(f"let {part.strip()!r} is not NAME = EXPR")
        fields: list[str] = []

        def placeholder(m: re.Match) -> str:
            fields.append(m[1].strip())
            return f" _field{len(fields) - 1} "

        try:
            tree = ast.parse(_LET_FIELD.sub(placeholder, expr).strip(), mode="eval").body
        except SyntaxError:
            raise TableDataError(f"let {name!r}: {expr.strip()!r} is not an expression") from None
        for node in ast.walk(tree):
            if not isinstance(node, (ast.BinOp, ast.UnaryOp, ast.Name, ast.Load, *_OPERATORS)) and not (
                    isinstance(node, ast.Constant) and type(node.value) in (int, float)):
                raise TableDataError(f"let {name!r}: {expr.strip()!r} is not arithmetic (numbers, names, {{fields}}, + - * / **)")
        lets.append((name, tree, fields))
    return lets


def _evaluate(node: ast.expr, names: dict, let: str) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name):
        if node.id not in names:
            raise TableDataError(f"let {let!r}: no name {node.id!r} (a let reads the lets above it, and {{fields}})")
        return names[node.id]
    operands = [_evaluate(n, names, let) for n in ((node.left, node.right) if isinstance(node, ast.BinOp) else (node.operand,))]
    if any(v is MISSING or v is None for v in operands):
        return MISSING
    for v in operands:
        if isinstance(v, str) or not isinstance(v, (int, float)):
            raise TableDataError(f"let {let!r}: {v!r} is not a number")
    try:
        return _OPERATORS[type(node.op)](*operands)
    except ZeroDivisionError:
        raise TableDataError(f"let {let!r}: division by zero") from None


class _Scope(dict):
    """A row's names with the table's lets over them."""

    def __init__(self, lets: dict, base: Any):
        super().__init__(lets)
        self.base = base

    def __missing__(self, key: Any) -> Any:
        return self.base[key]

    def __iter__(self):  # the names an error message lists
        return iter([*dict.keys(self), *self.base])


def _with_lets(context: Any, lets: list, formatter: string.Formatter) -> Any:
    if not lets:
        return context
    scope = _Scope({}, context)
    for name, tree, fields in lets:
        names = dict(dict.items(scope))
        for i, field in enumerate(fields):
            try:
                names[f"_field{i}"] = formatter.get_field(field, (), scope)[0]
            except (KeyError, IndexError) as e:
                raise TableDataError(f"let {name!r}: no key {e} in the data") from None
        scope[name] = _evaluate(tree, names, name)
    return scope


# ---------------------------------------------------------------------------------------------------------- rendering


def _nest(members: list[dict], pivot: list[str], known: list[set], level: int = 0) -> _Lookup:
    """The records of one row under their pivot values, one level per pivot key."""
    groups: dict = {}
    for r in members:
        groups.setdefault(r[pivot[level]], []).append(r)
    if level == len(pivot) - 1:
        return _Lookup({v: rs[0] for v, rs in groups.items()}, known[level])
    return _Lookup({v: _nest(rs, pivot, known, level + 1) for v, rs in groups.items()}, known[level])


class _RowContext(dict):
    """A pivoted row's names: the pivot's first-level values (missing ones ``–``), then its first record's fields."""

    def __init__(self, fields: dict, pivoted: _Lookup):
        super().__init__()
        self.fields, self.pivoted = fields, pivoted

    def __missing__(self, key: str) -> Any:
        try:
            return self.pivoted[key]
        except KeyError:
            return self.fields[key]

    def __iter__(self):  # the names an error message lists
        return iter([*map(str, self.pivoted.known), *self.fields])


def _rows_of(records: list[dict], index: list[str], pivot: list[str]) -> list[dict]:
    """The rows' contexts: one per record, or one per index value with the pivot's records under their values."""
    if not pivot:
        return records
    if not index:
        raise TableDataError(":pivot: needs :index:, the keys that make a row")
    for key in index + pivot:
        if not all(key in r for r in records):
            raise TableDataError(f"index or pivot key {key!r} is not in every record")
    known = [{r[key] for r in records} for key in pivot]
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(tuple(r[k] for k in index), []).append(r)
    return [_RowContext(members[0], _nest(members, pivot, known)) for members in groups.values()]


def render_markdown(template: list[str], data: list[Any], *, records: str | None = None, joins: str | None = None,
                    filter_expr: str | None = None, index: str | None = None, pivot: str | None = None,
                    labels: str | None = None, file_stems: list[str] | None = None, key: str | None = None,
                    by: str | None = None, lets: str | None = None) -> str:
    """The Markdown pipe table of a ``results-table`` directive, from its body (``template``) and its files' data.

    Parameters
    ----------
    template : list of str
        The directive's body: a header row, a separator row, then row templates (``str.format`` over the data).
    data : list
        Each file's data, as :func:`load` returns it.
    records, joins, filter_expr, index, pivot, labels, key, by, lets : str, optional
        The directive's options of those names (``:filter:`` is ``filter_expr``, ``:join:`` ``joins``, ``:let:``
        ``lets``), as the page writes them.
    file_stems : list of str, optional
        Each file's stem, stored in its records as ``file`` when there are several files.

    Raises
    ------
    TableDataError
        Where the template, the options and the data do not fit each other.
    """
    lines = [line.strip() for line in template if line.strip()]
    if len(lines) < 3 or not all(line.startswith("|") for line in lines):
        raise TableDataError("the body must be a Markdown table: a header row, a separator row and row templates")
    header, separator, row_templates = lines[0], lines[1], lines[2:]
    width = len(_cells(header))
    formatter = _Formatter(parse_labels(labels or ""))
    if key is not None:
        data = [select_key(d, key) for d in data]
    if by is not None:
        data = [records_by(d, by.strip()) for d in data]
    derived = parse_lets(lets or "")
    top = data[0] if isinstance(data[0], dict) else {"rows": len(data[0])}

    def fill(line: str, context: Any) -> str:
        cells = _cells(line)
        if len(cells) != width:
            raise TableDataError(f"row {line!r} has {len(cells)} cells, the header {width}")
        out = []
        for cell in cells:
            try:
                text = formatter.vformat(cell, (), context)
            except (KeyError, IndexError) as e:
                known = ", ".join(sorted(map(str, context))) if isinstance(context, dict) else ""
                raise TableDataError(f"cell {cell!r}: no key {e} in the data (its keys: {known[:400]})") from None
            except (ValueError, TypeError) as e:
                raise TableDataError(f"cell {cell!r}: {e}") from None
            out.append(text.replace("|", "\\|"))
        return "| " + " | ".join(out) + " |"

    tabular = records is not None or any(isinstance(d, list) for d in data)
    if not tabular:
        if filter_expr or index or pivot or joins:
            raise TableDataError(":filter:, :index:, :pivot: and :join: need records (a table file, or :records:)")
        body = [fill(line, _with_lets(top, derived, formatter)) for line in row_templates]
    else:
        rows: list[dict] = []
        for n, d in enumerate(data):
            if records is not None:
                if not isinstance(d, dict):
                    raise TableDataError(":records: picks records out of a JSON object")
                found = list(records_at(d, records))
                for name, path in _parse_joins(joins):
                    others = {tuple(sorted(k.items())): r for k, r in records_at(d, path)}
                    for keys, r in found:
                        r[name] = others.get(tuple(sorted(keys.items())), MISSING)
                recs = [r for _, r in found]
            elif isinstance(d, list):
                recs = [dict(r) for r in d]
            else:
                raise TableDataError("a JSON file among table files needs :records:")
            if file_stems and len(data) > 1:
                for r in recs:
                    r["file"] = file_stems[n]
            rows.extend(recs)
        if filter_expr:
            rows = [r for r in rows if parse_filter(filter_expr)(r)]
        if not rows:
            raise TableDataError("no record is left to show (check :filter: and :records:)")
        body = [fill(line, scope) for context in _rows_of(rows, _keys(index), _keys(pivot))
                for scope in [_with_lets(context, derived, formatter)] for line in row_templates]
    return "\n".join([fill(header, top), separator, *body])


#: The directive's options, as render_markdown's arguments.
OPTION_ARGUMENTS = {"records": "records", "join": "joins", "filter": "filter_expr", "index": "index", "pivot": "pivot",
                    "labels": "labels", "key": "key", "by": "by", "let": "lets"}


def render_files(template: list[str], paths: list[Path], options: dict[str, str]) -> str:
    """The Markdown table of a ``results-table`` directive: its body, its files (resolved) and its options by name."""
    unknown = set(options) - set(OPTION_ARGUMENTS)
    if unknown:
        raise TableDataError(f"unknown option {', '.join(sorted(unknown))} (options: {', '.join(OPTION_ARGUMENTS)})")
    return render_markdown(template, [load(p) for p in paths], file_stems=[p.stem for p in paths],
                           **{OPTION_ARGUMENTS[name]: value for name, value in options.items()})


def _parse_joins(text: str | None) -> list[tuple[str, str]]:
    joins = []
    for part in (p for p in (text or "").split(";") if p.strip()):
        if "=" not in part:
            raise TableDataError(f"join {part.strip()!r} is not NAME = PATH")
        name, path = part.split("=", 1)
        joins.append((name.strip(), path.strip()))
    return joins


class ResultsTable(SphinxDirective):
    """``results-table``: a Markdown table rendered from committed study files (see the module's docstring)."""

    required_arguments = 1
    optional_arguments = 8
    has_content = True
    option_spec = {
        "records": directives.unchanged,
        "join": directives.unchanged,
        "filter": directives.unchanged,
        "index": directives.unchanged,
        "pivot": directives.unchanged,
        "labels": directives.unchanged,
        "key": directives.unchanged,
        "by": directives.unchanged,
        "let": directives.unchanged,
    }

    def run(self) -> list[nodes.Node]:
        paths = []
        for argument in self.arguments:
            _, absolute = self.env.relfn2path(argument, self.env.docname)
            paths.append(Path(absolute))
            self.env.note_dependency(absolute)
        try:
            text = render_files(list(self.content), paths, self.options)
        except TableDataError as e:
            raise self.error(f"results-table {' '.join(self.arguments)}: {e}") from None
        container = nodes.container(classes=["results-table"])
        self.state.nested_parse(StringList(text.splitlines(), source=str(paths[0])), self.content_offset, container)
        return [container]


def setup(app: Sphinx) -> dict:
    app.add_directive("results-table", ResultsTable)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}


__all__ = ["ResultsTable", "TableDataError", "load", "render_markdown", "render_files", "records_at", "parse_filter",
           "parse_lets", "select_key", "records_by", "setup"]

