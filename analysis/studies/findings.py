"""What the corrected model changed in the paper's findings: Table 5's ranking, Eqs 15–20, UCS/TS at
the base, the size effect — old model, new model and the paper side by side (`make findings`).

The old model's outputs are read from the git commit that last held them (OLD_COMMIT, the
repository's history keeps them; ``OLD=<rev>`` overrides), the new ones from the working tree, both
through the same ``extract`` (no I/O in it: it is given a reader).  Writes
``results/model_change/findings.json`` and ``findings.md``; a study whose outputs are still of the
old model in the working tree is reported as "not re-run yet" (its records say which model).
"""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys

import pandas as pd

from analysis.campaign import records

REPO = records.REPO
# the last commit with every study of model version 1 (before the re-run on model version 2)
OLD_COMMIT = "b497748"
PROPS = ("E", "nu", "UCS", "TS")
PAPER_PARAMS = {"k_star": "K_STAR", "E_star": "E_STAR", "t": "T_BOND", "c": "C_BOND", "phi_b": "PHI_B"}


def reader_at(commit: str):
    """A reader of repository files as they were at ``commit`` (None for a file it did not have)."""
    def read(path):
        proc = subprocess.run(["git", "-C", REPO, "show", f"{commit}:{path}"], capture_output=True, text=True)
        return proc.stdout if proc.returncode == 0 else None
    return read


def read_tree(path):
    full = os.path.join(REPO, path)
    return open(full).read() if os.path.exists(full) else None


def _csv(read, path, **kw):
    text = read(path)
    return pd.read_csv(io.StringIO(text), **kw) if text is not None else None


def extract(read) -> dict:
    """The findings in one results tree: each entry None if its study is missing."""
    out = {}
    t5 = _csv(read, "results/sensitivity/table5.csv", index_col=0)
    if t5 is not None:
        out["table5_ranking"] = {p: list(t5[p].sort_values(ascending=False).index) for p in PROPS if p in t5}
        out["table5_cov_pct"] = {p: {k: float(v) for k, v in t5[p].items()} for p in PROPS if p in t5}
    runs = _csv(read, "results/sensitivity/runs.csv")
    if runs is not None:
        base = runs.set_index("job")
        out["model_version"] = int(records.model_version(dict(base.iloc[0]))) if "model_version" in base else 1
        if "ucs_base" in base.index and "dtt_base" in base.index:
            ucs, ts = float(base.loc["ucs_base", "UCS_MPa"]), float(base.loc["dtt_base", "TS_MPa"])
            out["base"] = {"UCS_MPa": ucs, "TS_MPa": ts, "UCS_over_TS": ucs / ts,
                           "E_GPa": float(base.loc["ucs_base", "E_GPa"]), "nu": float(base.loc["ucs_base", "nu"])}
    coef = read("results/regression/coefficients.json")
    if coef is not None:
        c = json.loads(coef)
        out["regressions"] = {name: {"terms": {t: v["value"] for t, v in c[name]["coefficients"].items()},
                                     "R2": c[name]["R2"], "n": c[name]["n"]}
                              for name in ("eq15_nu", "eq17_E", "eq19_TS", "eq20_UCS") if name in c}
    wd = _csv(read, "results/wd_sweep/table.csv", index_col="WD")
    if wd is not None:
        lo, hi = wd.index.min(), wd.index.max()
        out["size_effect"] = {f"{p}_at_wd{w:g}": float(wd.loc[w, f"{p}_mean"]) for p in ("UCS", "E", "nu")
                              for w in (lo, 45, hi) if w in wd.index}
        out["size_effect"]["UCS_change_45_to_max_pct"] = float(100 * (wd.loc[hi, "UCS_mean"] / wd.loc[45, "UCS_mean"] - 1)) \
            if 45 in wd.index else None
    return out


def paper_findings(paper: dict) -> dict:
    t5 = paper["table5_cov_pct"]
    cols = t5["columns"]
    cov = {p: {PAPER_PARAMS[k]: t5[k][i] for k in PAPER_PARAMS} for i, p in enumerate(cols)}
    t2 = paper["table2_elements_per_bond"]
    row = dict(zip(t2["columns"], next(r for r in t2["rows"] if r[0] == 3)))      # Nr = 3, the paper's choice
    return {"table5_ranking": {p: sorted(cov[p], key=cov[p].get, reverse=True) for p in cols},
            "table5_cov_pct": cov, "base": {"UCS_MPa": row["UCS_MPa"], "TS_MPa": row["TS_MPa"],
                                            "UCS_over_TS": row["UCS_MPa"] / row["TS_MPa"]}}


def toward(old, new, paper) -> str:
    """'toward' the paper if the new value is nearer to it than the old one, else 'away' ('' if unknown)."""
    if old is None or new is None or paper is None:
        return ""
    return "toward the paper" if abs(new - paper) < abs(old - paper) else "away from the paper" \
        if abs(new - paper) > abs(old - paper) else "no change"


def report(old: dict, new: dict, paper: dict, old_commit: str) -> str:
    lines = ["# What the corrected model changed in the paper's findings", "",
             f"Made by `make findings`: the old model's outputs as of commit {old_commit}, the new model's from the "
             "working tree, and the paper's (PFC2D).", ""]
    same = new.get("model_version", 1) == old.get("model_version", 1)
    if same:
        lines += [f"**The studies in the working tree are still of model version {new.get('model_version', 1)}: "
                  "not re-run yet.** The columns below are then the same.", ""]
    lines += ["## Table 5: which micro-parameter moves each property most", "",
              "| property | paper | old model | new model | new leader as the paper's |", "|---|---|---|---|---|"]
    for p in PROPS:
        ranks = [d.get("table5_ranking", {}).get(p, []) for d in (paper, old, new)]
        cells = [" > ".join(r[:3]) for r in ranks]
        same = "yes" if ranks[0][:1] == ranks[2][:1] else "no"
        lines.append(f"| {p} | " + " | ".join(cells) + f" | {same} |")
    lines += ["", "## UCS/TS at the Table 4 base", ""]
    ob, nb, pb = old.get("base", {}), new.get("base", {}), paper["base"]
    lines.append(f"- old {ob.get('UCS_over_TS', float('nan')):.1f}, new {nb.get('UCS_over_TS', float('nan')):.1f}, "
                 f"paper {pb['UCS_over_TS']:.1f} (its Table 2, Nr = 3: UCS {pb['UCS_MPa']:g}, TS {pb['TS_MPa']:g} MPa): "
                 f"{toward(ob.get('UCS_over_TS'), nb.get('UCS_over_TS'), pb['UCS_over_TS']) or 'not comparable'}.")
    lines += ["", "## Eqs 15–20 (ours; the paper's coefficients are in results/regression/report.md)", "",
              "| relationship | term | old | new |", "|---|---|---|---|"]
    for name, fit in new.get("regressions", old.get("regressions", {})).items():
        for term in fit["terms"]:
            o = old.get("regressions", {}).get(name, {}).get("terms", {}).get(term)
            n = new.get("regressions", {}).get(name, {}).get("terms", {}).get(term)
            lines.append(f"| {name} | {term} | {'' if o is None else f'{o:.4g}'} | {'' if n is None else f'{n:.4g}'} |")
    lines += ["", "## The size effect (w/d sweep)", ""]
    for key in sorted(set(old.get("size_effect", {})) | set(new.get("size_effect", {}))):
        o, n = old.get("size_effect", {}).get(key), new.get("size_effect", {}).get(key)
        lines.append(f"- {key}: old {o if o is None else f'{o:.4g}'}, new {n if n is None else f'{n:.4g}'}")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    old_commit = next((a.split("=", 1)[1] for a in argv if a.startswith("OLD=") and a.split("=", 1)[1]), OLD_COMMIT)
    old, new = extract(reader_at(old_commit)), extract(read_tree)
    paper = paper_findings(json.load(open(os.path.join(REPO, "analysis", "paper_reference.json"))))
    folder = os.path.join(REPO, "results", "model_change")
    records.write_text(os.path.join(folder, "findings.json"),
                       json.dumps(records.clean({"old_commit": old_commit, "old": old, "new": new, "paper": paper}),
                                  indent=1) + "\n")
    text = report(old, new, paper, old_commit)
    records.write_text(os.path.join(folder, "findings.md"), text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
