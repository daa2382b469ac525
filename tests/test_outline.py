"""Outlines: containment, areas, refusals of impossible outlines."""
import math

import numpy as np
import pytest

from analysis.model import outline as ol


def test_disc_and_rectangle_contain_what_they_should():
    d = ol.Disc(0.054)
    pts = np.array([[0.027, 0.027], [0.0, 0.0], [0.027, 0.0539], [0.054, 0.027]])
    assert d.contains(pts).tolist() == [True, False, True, True]
    assert d.area() == pytest.approx(math.pi * 0.027 ** 2)
    r = ol.Rectangle(0.054, 0.108)
    assert r.contains(np.array([[0.01, 0.1], [0.06, 0.01]])).tolist() == [True, False]


def test_polygon_with_a_notch_contains_and_measures_right():
    # a 100 x 20 mm beam with a 2 mm wide, 6 mm deep notch in the middle of its lower edge
    beam = ol.Polygon(((0, 0), (0.049, 0), (0.049, 0.006), (0.051, 0.006), (0.051, 0), (0.1, 0), (0.1, 0.02),
                       (0, 0.02)))
    assert beam.area() == pytest.approx(0.1 * 0.02 - 0.002 * 0.006)
    inside = beam.contains(np.array([[0.05, 0.003], [0.05, 0.01], [0.02, 0.003], [0.2, 0.01]]))
    assert inside.tolist() == [False, True, True, False]
    assert beam.across() == pytest.approx(0.02)            # the hull's width is the beam's depth
    assert beam.resolution_length() == pytest.approx(0.1)


def test_square_polygon_matches_the_rectangle():
    sq = ol.Polygon(((0, 0), (1, 0), (1, 1), (0, 1)))
    pts = np.random.default_rng(1).uniform(-0.5, 1.5, (500, 2))
    assert (sq.contains(pts) == ol.Rectangle(1, 1).contains(pts)).all()
    assert sq.across() == pytest.approx(1.0)


@pytest.mark.parametrize("make, needle", [
    (lambda: ol.Polygon(((0, 0), (1, 1), (1, 0), (0, 1))), "crosses itself"),
    (lambda: ol.Polygon(((0, 0), (1, 0), (0, 0))), "at least 3 distinct vertices"),
    (lambda: ol.Polygon(((0, 0), (1, 0), (2, 0))), "no area"),
    (lambda: ol.Disc(0), "DIAMETER=0 is out of range"),
    (lambda: ol.Disc(-0.05), "DIAMETER=-0.05 is out of range"),
    (lambda: ol.Rectangle(0.05, "tall"), "HEIGHT='tall' is not a number"),
])
def test_impossible_outlines_are_refused_naming_the_parameter(make, needle):
    with pytest.raises(ol.OutlineError, match=needle):
        make()


def test_an_outline_smaller_than_a_few_particles_is_refused():
    with pytest.raises(ol.OutlineError, match="fewer than 4 particles"):
        ol.check_size(ol.Disc(0.005), median_diameter=0.002)
    ol.check_size(ol.Disc(0.054), median_diameter=0.0012)


def test_carving_keeps_centres_inside_and_gives_the_porosity():
    rng = np.random.default_rng(2)
    xy = rng.uniform(0, 1, (4000, 2))
    radii = np.full(len(xy), 0.005)
    disc = ol.Disc(1.0)
    keep, porosity = ol.carve(disc, xy, radii)
    assert len(keep) == pytest.approx(4000 * math.pi / 4, rel=0.05)
    assert porosity == pytest.approx(1 - len(keep) * math.pi * 0.005 ** 2 / disc.area())
    x0, y0, w, h = ol.block_for(disc, 0.1)
    assert (x0, y0, w, h) == pytest.approx((-0.1, -0.1, 1.2, 1.2))



def test_interior_statistics_leave_the_boundary_out():
    """A square lattice of touching disks: away from the edges, porosity 1 - π/4 and four bonded
    neighbours; the whole lattice has fewer bonds per particle (its edges)."""
    import math
    import numpy as np
    from analysis.model import packing
    r = 0.5
    xy = np.array([(i + 0.5, j + 0.5) for i in range(12) for j in range(12)], float)
    s = packing.interior_statistics(xy, np.full(len(xy), r), g0=1e-9, inset=2.0)
    assert s["interior_porosity"] == pytest.approx(1 - math.pi / 4, rel=0.02)
    assert s["interior_bonds_per_particle"] == pytest.approx(4.0)
    assert s["bonds_per_particle"] < 4.0 and s["interior_particles"] == 64
    assert s["extent_m"] == pytest.approx([12.0, 12.0])


def test_carving_study_pairs_walled_and_carved_specimens_by_seed():
    import pandas as pd
    from analysis.studies import carving
    rows = []
    for seed, (pw, pc) in enumerate(((0.170, 0.158), (0.165, 0.155), (0.172, 0.160)), start=1):
        row = dict(job=f"carving_wd20_seed{seed}", WD=20, SEED=seed)
        for kind, p in (("walls", pw), ("carved", pc)):
            row.update({f"{kind}_porosity": p + 0.005, f"{kind}_bonds_per_particle": 4.5,
                        f"{kind}_interior_porosity": p, f"{kind}_interior_bonds_per_particle": 4.7 + (0.1 if kind == "carved" else 0)})
        rows.append(row)
    table = carving.compare(pd.DataFrame(rows))
    assert table.loc[20.0, "diff_interior_porosity"] == pytest.approx(-0.0113, abs=1e-4)
    assert table.loc[20.0, "diff_interior_bonds_per_particle"] == pytest.approx(0.1)
    assert "w/d 20: interior porosity 0.1690 walled, 0.1577 carved" in carving.report(table)


def test_a_carved_specimen_with_capped_ends_fails_in_its_body(scene):
    """CARVED=1: the UCS test of a rectangle carved from a block.  Its rough ends are capped (every
    particle within a median diameter of an end rides with the platen), so it does not crush at a
    few protruding particles: the first cracks form in its body, and the platens' E differs from the
    central gauge's only by the caps' rigid depth (2 of 16 diameters at w/d 8)."""
    r = scene("uniaxial_compression", WD=8, CARVED=1)
    assert min(r["capped_particles"]) >= 3
    end = 1.0 / 16
    assert sum(h < end or h > 1 - end for h in r["first_crack_heights"]) <= 1
    assert r["E_GPa"] == pytest.approx(r["E_gauge_GPa"], rel=0.25) and r["UCS_MPa"] > 0


def test_carved_ucs_tests_are_compared_with_walled_tests_at_the_same_seeds_and_inputs():
    import pandas as pd
    from analysis.model import parameters
    from analysis.studies import carving
    base = dict(parameters.defaults("ucs"), WD=45, test="uniaxial_compression")
    carved = pd.DataFrame([dict(base, job=f"ucs_carved_wd45_seed{s}", SEED=s, CARVED=1, UCS_MPa=u, E_GPa=18.6,
                                E_gauge_GPa=18.5, nu=0.16) for s, u in ((1, 71.0), (2, 74.0), (3, 70.0))])
    walled = pd.DataFrame([dict(base, job=f"ucs_ds1_s{s}", SEED=s, UCS_MPa=u, E_GPa=18.5, E_gauge_GPa=e, nu=0.16)
                           for s, u, e in ((3, 68.0, 18.3), (1, 69.0, 18.4), (2, 72.0, 18.5))]
                          + [dict(base, job="ucs_ds10_s1", SEED=1, DENSITY_SCALING=10.0, UCS_MPa=75.0, E_GPa=18.6,
                                  E_gauge_GPa=18.4, nu=0.16)])
    twins = carving.walled_twins(carved, walled)
    assert list(twins["job"]) == ["ucs_ds1_s1", "ucs_ds1_s2", "ucs_ds1_s3"]
    ucs = carving.compare_ucs(carved, twins)
    assert ucs.loc["UCS_MPa", "diff_pct"] == pytest.approx(100 * 2.0 / 69.666667, rel=1e-4)
    # two samples of three: sd 2.0817 (walled) and 2.0817 (carved), standard error sqrt(2/3) sd
    assert ucs.loc["UCS_MPa", "diff_in_se"] == pytest.approx(2.0 / (2.081666 * (2 / 3) ** 0.5), rel=1e-4)
    assert "Within two standard errors (the seed scatter of a 3-seed mean): UCS_MPa" in \
        "\n".join(carving.report_ucs(ucs, 45))
    with pytest.raises(LookupError, match="ucs_carved_wd45_seed1"):
        carving.walled_twins(carved, walled[walled["DENSITY_SCALING"] == 10.0])
