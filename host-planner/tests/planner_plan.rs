use host_planner::planner::{PlanOptions, plan_scene};
use host_planner::scene::Scene;

#[test]
fn demo_scene_plans() {
    let scene = Scene::demo();
    let t = std::time::Instant::now();
    let out = plan_scene(&scene, &PlanOptions::default(), &mut |p| eprintln!("{p:?}"));
    eprintln!("time {:?}", t.elapsed());
    match &out {
        Ok(o) => {
            for s in &o.diagnostics.segments {
                eprintln!("seg {} E {} evals {} sim {} t {}", s.index, s.energy, s.evaluations, s.simulated, s.time_s);
                eprintln!("{:?}", s.v);
            }
        }
        Err(e) => eprintln!("{e}"),
    }
    out.unwrap();
}
