use host_planner::suite::{SuiteOptions, run_suite};

#[test]
fn suite_plans_every_scene() {
    let opts = SuiteOptions { compare_budget: 1500, ..SuiteOptions::default() };
    let r = run_suite(&[1, 2], &opts);
    eprintln!("{r}");
    assert_eq!(r.success_rate, 1.0, "{r}");
}
