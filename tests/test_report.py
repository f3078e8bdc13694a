"""`snakemake --report` on the CI grid, opened in a real headless browser (Debian chromium)."""

from snakerun import CI_CONFIG, artifacts_dir, snakemake

#: (category, subcategory) -> {file listed: the caption's first words}.
EXPECTED = {
    ("Figures", None): {f"results/figures/fig{k}.png": f"Fig. {k}." for k in range(1, 7)},
    ("Convergence", None): {
        "results/figures/convergence/effective_modulus.png": "Resolution convergence of",
        "results/figures/convergence/dem_ks_f_n.png": "Resolution convergence of",
    },
    ("Fracture", "Strength"): {"results/figures/strength.png": "Strength."},
    ("Fracture", "Response curves"): {"results/figures/response.png": "Response curves."},
    ("Fracture", "Crack maps"): {
        "results/figures/cracks/n100_s1/nd8_rho_m0.05/tension_kp25_pm0.001.png": "Crack map.",
    },
}


def test_the_report_renders_with_its_landing_page_figures_and_captions(ci_grid, browser):
    report = ci_grid / "report.html"
    proc = snakemake(ci_grid, "--configfile", str(CI_CONFIG), "--report", str(report))
    assert proc.returncode == 0, proc.stderr[-2000:]
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(report.as_uri())
    page.wait_for_selector("text=Where each figure comes from", timeout=30_000)
    landing = page.inner_text("body")
    assert "Sub-particle stress transmission in granular solids" in landing
    assert "10 nodes per mean diameter" in landing  # rendered from the config
    shots = artifacts_dir()
    page.screenshot(path=str(shots / "report_landing.png"))
    for (category, subcategory), figures in EXPECTED.items():
        for path, caption in figures.items():
            page.get_by_text(category, exact=True).first.click()
            if subcategory:
                page.get_by_text(subcategory, exact=True).first.click()
            row = page.locator("tr", has_text=path)
            assert row.count() == 1, f"{path} is not listed under {category} {subcategory}"
            row.locator("a[iconname=information-circle]").click()
            page.wait_for_selector("text=DESCRIPTION")
            assert caption in page.inner_text("body"), f"{path}: caption {caption!r} missing"
            page.goto(report.as_uri())
    page.get_by_text("Figures", exact=True).first.click()
    page.locator("tr", has_text="results/figures/fig4.png").locator("a[iconname=eye]").click()
    page.wait_for_timeout(500)
    page.screenshot(path=str(shots / "report_fig4.png"))
    assert not errors, errors
    print(f"report screenshots in {shots}")
