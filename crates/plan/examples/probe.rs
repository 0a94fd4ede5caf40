use elast_plan::toy::ToyModel;
use elast_plan::*;
fn main() {
    let mut m = ToyModel::s_corridor();
    let cfg = PlannerConfig {
        seed: 0,
        n_iter: 10000,
        ..Default::default()
    };
    let mut p = Planner::new(cfg).unwrap();
    let r = p.solve_default(&mut m, &[-0.8, -0.8], &[0.8, 0.8]).unwrap();
    let t = &r.tree;
    // ascii map 40x40
    let mut g = vec![vec![' '; 40]; 40];
    for i in 0..t.len() {
        let z = t.latent(i);
        let x = ((z[0] + 1.0) * 20.0).min(39.0) as usize;
        let y = ((z[1] + 1.0) * 20.0).min(39.0) as usize;
        g[39 - y][x] = '#';
    }
    for row in g {
        println!("|{}|", row.into_iter().collect::<String>());
    }
    println!("{:?}", r.stats);
}
