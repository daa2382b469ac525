"""Envelope fits recover known parameters from synthetic peaks (with and without scatter)."""
import math

import numpy as np
import pytest

from analysis.fits import envelope


def test_mohr_coulomb_recovers_phi_and_c():
    phi, c = math.radians(50.0), 20.0
    q = (1 + math.sin(phi)) / (1 - math.sin(phi))
    sigma_c = 2 * c * math.cos(phi) / (1 - math.sin(phi))
    s3 = np.repeat([0, 10, 20, 30, 40], 3).astype(float)
    fit = envelope.fit_mohr_coulomb(s3, envelope.mohr_coulomb_sigma1(s3, sigma_c, q))
    assert fit["phi_deg"] == pytest.approx(50.0, abs=1e-6)
    assert fit["c_MPa"] == pytest.approx(20.0, rel=1e-6)
    assert fit["R2"] == pytest.approx(1.0)


def test_mohr_coulomb_intervals_cover_the_truth_with_scatter():
    rng = np.random.default_rng(3)
    s3 = np.repeat([0, 10, 20, 30, 40], 3).astype(float)
    s1 = 100 + 6.0 * s3 + rng.normal(0, 3.0, len(s3))
    fit = envelope.fit_mohr_coulomb(s3, s1)
    true_phi = math.degrees(math.asin(5 / 7))
    assert fit["phi_ci95_deg"][0] < true_phi < fit["phi_ci95_deg"][1]
    assert fit["c_ci95_MPa"][0] < 100 / (2 * math.sqrt(6)) < fit["c_ci95_MPa"][1]
    assert fit["phi_se_deg"] > 0 and fit["c_se_MPa"] > 0


def test_hoek_brown_recovers_m_i_and_sigma_ci():
    s3 = np.repeat([0, 8, 16, 24, 32], 3).astype(float)
    s1 = envelope.hoek_brown_sigma1(s3, 70.0, 32.0)
    fit = envelope.fit_hoek_brown(s3, s1)
    assert fit["m_i"] == pytest.approx(32.0, rel=1e-4)
    assert fit["sigma_ci_MPa"] == pytest.approx(70.0, rel=1e-4)
    assert fit["R2"] == pytest.approx(1.0)


def test_hoek_brown_interval_covers_the_truth_with_scatter():
    rng = np.random.default_rng(11)
    s3 = np.repeat([0, 8, 16, 24, 32], 3).astype(float)
    s1 = envelope.hoek_brown_sigma1(s3, 70.0, 17.0) * (1 + rng.normal(0, 0.02, len(s3)))
    fit = envelope.fit_hoek_brown(s3, s1)
    assert fit["m_i_ci95"][0] < 17.0 < fit["m_i_ci95"][1]
    assert fit["sigma_ci_ci95_MPa"][0] < 70.0 < fit["sigma_ci_ci95_MPa"][1]


def test_too_few_points_are_refused():
    with pytest.raises(envelope.EnvelopeError, match="at least 3 peaks"):
        envelope.fit_hoek_brown([0, 10], [70, 140])
    with pytest.raises(envelope.EnvelopeError, match="2 or more confinements"):
        envelope.fit_mohr_coulomb([10, 10, 10], [140, 141, 139])


def test_confinements_span_zero_to_half_the_ucs():
    assert envelope.confinements(70.0) == [0.0, 8.8, 17.5, 26.2, 35.0]
    with pytest.raises(ValueError):
        envelope.confinements(-1)


def test_envelope_campaign_resumes_after_kill_and_fits_rising_peaks(tmp_path):
    """`make envelope` on a tiny specimen: killed with -9 after its first record, run again, it
    finishes with exactly one record per job, and its fits rest on peaks that rise with σ3."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time
    from conftest import REPO
    cmd = [sys.executable, "-m", "analysis.studies.envelope_study", "NAME=killtest", "WD=8", "SEEDS=1", "LEVELS=3",
           "UCS=40", "JOBS=2", f"OUT_DIR={tmp_path}"]
    env = dict(os.environ, FJM_CACHE_DIR=str(tmp_path / "cache"))
    records = tmp_path / "results" / "envelope" / "killtest" / "records"
    first = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    deadline = time.time() + 300
    while time.time() < deadline and not (records.exists() and any(p.suffix == ".json" for p in records.iterdir())):
        time.sleep(0.2)
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    done = sorted(p.name for p in records.glob("*.json"))
    assert 1 <= len(done) < 3
    second = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert second.returncode == 0, second.stdout + second.stderr
    assert f"{len(done)} already done" in second.stdout
    assert sorted(p.name for p in records.glob("*.json")) == [f"biaxial_s3-{s}_seed1.json" for s in (0, 10, 20)]
    result = json.load(open(tmp_path / "results" / "envelope" / "killtest.json"))
    by = {c["sigma3_MPa"]: c["sigma1_mean_MPa"] for c in result["by_confinement"]}
    assert by[0.0] < by[10.0] < by[20.0]
    assert result["mohr_coulomb"]["phi_deg"] > 20 and result["hoek_brown"]["m_i"] > 0
    assert result["simulations"] == 3
    assert (tmp_path / "results" / "envelope" / "killtest.png").exists()
    summary = (tmp_path / "results" / "envelope" / "summary.md").read_text()
    assert "| killtest |" in summary


def test_envelope_study_refuses_bad_input_before_running(tmp_path):
    import json
    import subprocess
    import sys
    from conftest import REPO
    (tmp_path / "cal").mkdir()
    (tmp_path / "cal" / "old.json").write_text(json.dumps({"micro_parameters": {"E_STAR": 20.0},
                                                           "achieved": {"UCS_MPa": {"mean": 70.0}}}))
    for args, needle in ((["ROCK=basalt"], "ROCK=basalt: no calibration"),
                         (["ROCK=old", f"CALIBRATION_DIR={tmp_path / 'cal'}"], "was calibrated with model version 1"),
                         (["NAME=x", "SEEDS=0"], "SEEDS=0 is out of range"),
                         (["NAME=x", "E_STAR=-3"], "E_STAR=-3 is out of range"),
                         (["NAME=x", "UCS=5000", "E_STAR=20"], "UCS=5000 MPa: the confinements up to 2500 MPa"),
                         (["NAME=x", "PLAN=yes"], "PLAN=yes: must be 0 or 1")):
        proc = subprocess.run([sys.executable, "-m", "analysis.studies.envelope_study", *args, f"OUT_DIR={tmp_path}"],
                              cwd=REPO, capture_output=True, text=True)
        assert proc.returncode == 2 and needle in proc.stderr, (args, proc.stderr)
    assert not (tmp_path / "results").exists() and not (tmp_path / "campaigns").exists()


def test_the_envelope_plan_prices_the_runs_left_and_writes_nothing(tmp_path):
    """PLAN=1: the confinements and the runner's estimate of the jobs left; a cheaper envelope (lower
    UCS, so lower confinements) costs less; no table, record or result is written."""
    import subprocess
    import sys
    from conftest import REPO
    from analysis.studies import envelope_study as es
    strong = es.plan(es.resolve({"NAME": "x", "UCS": "80", "OUT_DIR": str(tmp_path)}))
    weak = es.plan(es.resolve({"NAME": "x", "UCS": "40", "OUT_DIR": str(tmp_path)}))
    assert strong["confinements_MPa"] == [0.0, 10.0, 20.0, 30.0, 40.0] and strong["ucs_from"] == "given"
    # the base's unconfined runs at w/d 20 may be the envelope sweep's, copied rather than run
    assert strong["jobs"] == 15 and strong["done"] == 0 and strong["to_run"] + strong["to_copy"] == 15
    assert 0 < weak["core_hours"] < strong["core_hours"]
    assert strong["wall_hours"] >= strong["core_hours"] / 2
    measured = es.plan(es.resolve({"NAME": "x", "OUT_DIR": str(tmp_path)}))
    assert measured["ucs_from"].startswith("Eq 20") and measured["ucs_MPa"] > 0
    proc = subprocess.run([sys.executable, "-m", "analysis.studies.envelope_study", "NAME=x", "UCS=80", "PLAN=1",
                           f"OUT_DIR={tmp_path}"], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0 and "x: the plan (PLAN=1: nothing runs" in proc.stdout, proc.stderr
    assert "15 runs, 0 done" in proc.stdout
    assert not any(tmp_path.iterdir())


def test_envelope_sweep_fits_each_point_and_finds_the_trends():
    """Synthetic sweep: φ rises with φb by construction; the analysis recovers the slope and the
    Hoek-Brown m_i of each point."""
    import pandas as pd
    from analysis.studies import envelope_sweep as es
    rows = []
    points = {"base": (35, 0.5, 1), "phib0": (0, 0.5, 1), "phib60": (60, 0.5, 1), "mu0.1": (35, 0.1, 1),
              "mu1": (35, 1.0, 1), "norolling": (35, 0.5, 0)}
    for point, (phib, mu, rolling) in points.items():
        phi = math.radians(30 + 0.25 * phib + (0 if rolling else -5))
        q = (1 + math.sin(phi)) / (1 - math.sin(phi))
        for s3 in (0.0, 12.0, 24.0, 36.0):
            for seed in (1, 2, 3):
                rows.append(dict(job=f"biaxial_{point}_s3-{s3:g}_seed{seed}", SIGMA3=s3, PHI_B=phib, MU=mu,
                                 BROKEN_ROLLING=rolling, sigma1_peak_MPa=70 + q * s3, stopped_by="post_peak_drop",
                                 WD=20))
    table = es.fit_points(pd.DataFrame(rows))
    assert table.loc["phib60", "phi_deg"] == pytest.approx(45.0, abs=1e-6)
    sw = es.sweeps(table)
    assert list(sw["PHI_B"].index) == ["phib0", "base", "phib60"]
    assert es.trend(sw["PHI_B"], "PHI_B", "phi_deg") == pytest.approx(0.25, rel=1e-6)
    assert abs(es.trend(sw["MU"], "MU", "phi_deg")) < 1e-6
    text = es.report(table)
    assert "Without the broken interfaces' rotation limit" in text and "φ 33.8°" in text
    assert "w/d 20;" in text
    # the base's φ (38.75°, no scatter) is below hard rocks' 45–60°; φb 0 gives 30°, φb 60° 45°
    assert "φ = 38.8° [38.8, 38.8], below that range even at its upper 95 % bound" in text
    assert "from 30.0° (phib0) to 45.0° (phib60)" in text


def test_envelope_sweep_fits_the_calibrations_first_guess_relationship_per_seed():
    """Synthetic sweep whose Hoek-Brown m_i follows ln m_i = 2 + 0.9 tan φb (μ does nothing), with
    a seed-to-seed scatter: the relationship keeps tan φb, drops μ and leaves the no-rolling point out."""
    import numpy as np
    import pandas as pd
    from analysis.fits import envelope as env
    from analysis.studies import envelope_sweep as es
    rng = np.random.default_rng(3)
    points = {"base": (35, 0.5, 1), "phib0": (0, 0.5, 1), "phib15": (15, 0.5, 1), "phib60": (60, 0.5, 1),
              "mu0.1": (35, 0.1, 1), "mu1": (35, 1.0, 1), "norolling": (35, 0.5, 0)}
    rows = []
    for point, (phib, mu, rolling) in points.items():
        for seed in (1, 2, 3):
            m_i = math.exp(2 + 0.9 * math.tan(math.radians(phib)) + rng.normal(0, 0.03)) * (0.5 if not rolling else 1)
            ucs = 70 * (1 + rng.normal(0, 0.02))
            for s3 in (0.0, 12.0, 24.0, 36.0):
                rows.append(dict(job=f"biaxial_{point}_s3-{s3:g}_seed{seed}", SIGMA3=s3, PHI_B=phib, MU=mu,
                                 K_STAR=2.0, T_BOND=4.0, C_BOND=40.0, BROKEN_ROLLING=rolling,
                                 sigma1_peak_MPa=float(env.hoek_brown_sigma1(s3, ucs, m_i)), stopped_by="post_peak_drop"))
    seeds = es.per_seed(pd.DataFrame(rows))
    assert len(seeds) == 18 and "norolling" not in set(seeds["point"])
    # a seed whose unconfined run is still to come (a sweep under way) waits: no unanchored σci
    partial = pd.DataFrame([r for r in rows if r["job"] != "biaxial_phib60_s3-0_seed3"])
    assert len(es.per_seed(partial)) == 17 and not ((es.per_seed(partial)["point"] == "phib60")
                                                    & (es.per_seed(partial)["seed"] == 3)).any()
    rels = es.relationships(seeds)
    fit = rels["m_i"]
    assert fit["terms"] == ["tan_phi_b"]
    assert fit["coefficients"]["tan_phi_b"]["ci95"][0] < 0.9 < fit["coefficients"]["tan_phi_b"]["ci95"][1]
    assert fit["domain"]["PHI_B"] == [0.0, 60.0]
    assert "tan_phi_b" in rels["phi_deg"]["terms"]
    assert "first-guess relationships" in "\n".join(es.relationship_markdown(rels))


def test_envelope_sweep_under_way_reports_points_without_a_fit_yet():
    """A sweep with two confinements per point so far (too few for either fit): the table keeps the
    fit columns empty, the report says no fit yet and the relationships are refused by their count."""
    import pandas as pd
    from analysis.studies import envelope_sweep as es
    rows = [dict(job=f"biaxial_{point}_s3-{s3:g}_seed1", SIGMA3=s3, PHI_B=phib, MU=0.5, K_STAR=2.0, T_BOND=4.0,
                 C_BOND=40.0, BROKEN_ROLLING=1, sigma1_peak_MPa=65 + 5 * s3, stopped_by="post_peak_drop", WD=20)
            for point, phib in (("base", 35), ("phib60", 60)) for s3 in (0.0, 36.0)]
    runs = pd.DataFrame(rows)
    table = es.fit_points(runs)
    assert table["phi_deg"].isna().all() and table["m_i"].isna().all()
    assert list(table["UCS_MPa"]) == [65.0, 65.0]
    text = es.report(table)
    assert "No fit at the base point yet." in text
    rels = es.relationships(es.per_seed(runs))
    assert "0 points are too few" in rels["m_i"]["error"]


def test_runs_that_carried_more_after_failing_are_also_fitted_on_their_first_peaks():
    """A confined run whose deviator fell > 10 % and then rose past its first peak (rehardened):
    the envelope is fitted on the largest stresses, as the lab reports them, and again on the first
    peaks; a known Mohr-Coulomb line is recovered from the first peaks."""
    import pandas as pd
    from analysis.studies import envelope_study as est
    rows = []
    for s3 in (0.0, 10.0, 20.0, 30.0):
        for seed in (1, 2, 3):
            first = 70 + 4.0 * s3
            later = first * (1.2 if s3 >= 20 else 1.0)       # the high confinements re-harden
            rows.append(dict(job=f"biaxial_s3-{s3:g}_seed{seed}", SIGMA3=s3, SEED=seed, sigma1_peak_MPa=later,
                             sigma1_first_peak_MPa=first, rehardened="True" if later > first else "False",
                             stopped_by="post_peak_drop", wall_time_s=60.0, confinement_max_dev_pct=0.5))
    study = dict(name="synthetic", source="test", wd=30.0, seeds=3, micro={}, m_i_lab=None)
    result = est.summarize(study, pd.DataFrame(rows))
    assert result["first_peak"]["rehardened_runs"] == 6
    assert result["first_peak"]["mohr_coulomb"]["q"] == pytest.approx(4.0, rel=1e-6)
    assert result["mohr_coulomb"]["q"] > 4.5
    # records without the first peak (older scenes) give no first-peak block
    old = est.summarize(study, pd.DataFrame(rows).drop(columns=["sigma1_first_peak_MPa", "rehardened"]))
    assert "first_peak" not in old


def test_envelope_sweep_keeps_a_point_of_t_over_c_out_of_the_phi_b_and_mu_sweeps():
    """A point that changes t (φb and μ at the base's) is its own line of the report, not a member of
    the φb or μ sweep."""
    import pandas as pd
    from analysis.studies import envelope_sweep as es
    rows = []
    for point, (phib, mu, t, slope) in {"base": (35, 0.5, 4, 3.0), "phib0": (0, 0.5, 4, 2.0),
                                         "mu1": (35, 1.0, 4, 3.0), "t8": (35, 0.5, 8, 4.0)}.items():
        for s3 in (0.0, 12.0, 24.0, 36.0):
            for seed in (1, 2, 3):
                rows.append(dict(job=f"biaxial_{point}_s3-{s3:g}_seed{seed}", SIGMA3=s3, PHI_B=phib, MU=mu,
                                 K_STAR=2.0, T_BOND=t, C_BOND=40.0, BROKEN_ROLLING=1,
                                 sigma1_peak_MPa=70 + slope * s3, stopped_by="post_peak_drop"))
    table = es.fit_points(pd.DataFrame(rows))
    sw = es.sweeps(table)
    assert list(sw["PHI_B"].index) == ["phib0", "base"] and list(sw["MU"].index) == ["base", "mu1"]
    text = es.report(table)
    assert "- T_BOND 4 → 8: φ 36.9° against 30.0°" in text


def test_the_hoek_brown_fit_does_not_follow_the_last_bits_of_its_start(monkeypatch):
    """The linearised start comes from a least-squares solve whose last bits differ from one CPU's
    BLAS to another's; the fit (committed to 10 digits) must not move with them."""
    rng = np.random.default_rng(5)
    s3 = np.repeat([0, 8, 16, 24, 32], 3).astype(float)
    s1 = envelope.hoek_brown_sigma1(s3, 70.0, 17.0) * (1 + rng.normal(0, 0.02, len(s3)))
    exact = envelope.fit_hoek_brown(s3, s1)
    polyfit = np.polyfit
    for ulps in (1, -2, 3):
        monkeypatch.setattr(np, "polyfit", lambda x, y, deg: polyfit(x, y, deg) * (1 + ulps * 2.2e-16))
        assert envelope.fit_hoek_brown(s3, s1) == exact


def _digest(path):
    import hashlib
    return hashlib.sha1(open(path, "rb").read()).hexdigest()


def _sweep_table(scatter_seed=2):
    import pandas as pd
    from analysis.studies import envelope_sweep as es
    rng, rows = np.random.default_rng(scatter_seed), []
    points = {"base": (35, 0.5, 1), "phib0": (0, 0.5, 1), "phib60": (60, 0.5, 1), "mu0.1": (35, 0.1, 1),
              "mu1": (35, 1.0, 1), "norolling": (35, 0.5, 0)}
    for point, (phib, mu, rolling) in points.items():
        q = 3 + 0.03 * phib - (0.4 if not rolling else 0)
        for s3 in (0.0, 12.0, 24.0, 36.0):
            for seed in (1, 2, 3):
                rows.append(dict(job=f"biaxial_{point}_s3-{s3:g}_seed{seed}", SIGMA3=s3, PHI_B=phib, MU=mu,
                                 BROKEN_ROLLING=rolling, stopped_by="post_peak_drop", WD=20,
                                 sigma1_peak_MPa=(70 + q * s3) * (1 + rng.normal(0, 0.02))))
    return es.fit_points(pd.DataFrame(rows))


def test_the_envelope_figures_do_not_follow_the_last_bits_of_the_fits(tmp_path):
    """A fit's last bits differ from one CPU's BLAS to another's (session 38: the regression's figures
    moved by a pixel on an AMD machine); the envelope sweep's and a rock's envelope figures are drawn
    from the fits as committed, so the PNG bytes do not move with them."""
    from analysis.studies import envelope_study, envelope_sweep as es
    table = _sweep_table()
    es.plot(table, str(tmp_path / "exact.png"))
    numeric = table.select_dtypes("float").columns
    for i, by in enumerate((3e-15, -5e-15)):
        nudged = table.copy()
        nudged[numeric] = nudged[numeric] * (1 + by)
        es.plot(nudged, str(tmp_path / f"nudged{i}.png"))
        assert _digest(tmp_path / f"nudged{i}.png") == _digest(tmp_path / "exact.png")

    s3 = np.repeat([0.0, 8, 16, 24, 32], 3)
    s1 = envelope.hoek_brown_sigma1(s3, 70.0, 17.0) * (1 + np.random.default_rng(4).normal(0, 0.02, len(s3)))
    result = {"sigma3_MPa": list(s3), "sigma1_peak_MPa": list(s1), "peak_found": [True] * len(s3),
              "mohr_coulomb": envelope.fit_mohr_coulomb(s3, s1), "hoek_brown": envelope.fit_hoek_brown(s3, s1),
              "m_i_lab": 17.0, "rock": "synthetic", "wd": 20.0, "seeds": 3}
    envelope_study.plot(result, str(tmp_path / "rock.png"))
    for i, by in enumerate((3e-15, -5e-15)):
        nudged = dict(result, mohr_coulomb={k: v * (1 + by) if isinstance(v, float) else v
                                            for k, v in result["mohr_coulomb"].items()},
                      hoek_brown={k: v * (1 + by) if isinstance(v, float) else v
                                  for k, v in result["hoek_brown"].items()})
        envelope_study.plot(nudged, str(tmp_path / f"rock{i}.png"))
        assert _digest(tmp_path / f"rock{i}.png") == _digest(tmp_path / "rock.png")


def test_the_crack_damage_ratio_is_read_in_deviator_terms_per_confinement():
    """σcd of each run (its dilatancy onset, σ1 at the volumetric strain's reversal) over the peak, both
    less σ3: a run that compacted up to its peak counts as 1, and the summary gives both ends."""
    import pandas as pd
    from analysis.studies import envelope_study as est
    rows = []
    for s3, ratio in ((0.0, 0.5), (20.0, 0.8)):
        for seed in (1, 2):
            peak = 100 + 4.0 * s3
            onset = s3 + ratio * (peak - s3) if seed == 1 else None      # seed 2 compacts to its peak
            rows.append(dict(job=f"biaxial_s3-{s3:g}_seed{seed}", SIGMA3=s3, SEED=seed, sigma1_peak_MPa=peak,
                             dilatancy_onset_MPa=onset, stopped_by="post_peak_drop", wall_time_s=60.0,
                             confinement_max_dev_pct=0.5))
    study = dict(name="synthetic", source="test", wd=30.0, seeds=2, micro={}, m_i_lab=None)
    result = est.summarize(study, pd.DataFrame(rows))
    by = {b["sigma3_MPa"]: b["crack_damage_q_ratio_mean"] for b in result["by_confinement"]}
    assert by == {0.0: pytest.approx(0.75), 20.0: pytest.approx(0.9)}
    row = est.summary_table([result]).loc["synthetic"]
    assert row["qcd_over_q_unconfined"] == pytest.approx(0.75) and row["qcd_over_q_top"] == pytest.approx(0.9)
    # records without the onset (older scenes): no ratio
    old = est.summarize(study, pd.DataFrame(rows).drop(columns=["dilatancy_onset_MPa"]))
    assert all(b["crack_damage_q_ratio_mean"] is None for b in old["by_confinement"])


def test_a_rock_s_confinements_come_from_its_target_ucs_once_calibrated_to_its_envelope(tmp_path):
    """A four-property calibration: the specimens' mean UCS (what they carry); an envelope calibration:
    the target's, at whose 0.25 and 0.5 its last confined tests ran (so that those runs serve)."""
    import json
    import os
    from conftest import REPO
    from analysis.studies import envelope_study as es
    cal = json.load(open(os.path.join(REPO, "results", "calibration", "coal.json")))
    four = es.resolve({"ROCK": "coal"})
    assert four["ucs"] == cal["achieved"]["UCS_MPa"]["mean"] and four["ucs_from"] == "the calibrated specimens' mean"
    (tmp_path / "coal.json").write_text(json.dumps(dict(cal, envelope={"kind": "m_i"})))
    enveloped = es.resolve({"ROCK": "coal", "CALIBRATION_DIR": str(tmp_path)})
    assert enveloped["ucs"] == cal["target"]["UCS_MPa"] and enveloped["ucs_from"] == "the calibration's target"
    assert "the calibration's target" in "\n".join(es.plan_lines(enveloped, es.plan(dict(enveloped, root=str(tmp_path)))))
