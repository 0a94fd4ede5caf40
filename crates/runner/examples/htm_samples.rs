//! A montage of observations hallucinated by an HTM model (and, below,
//! reconstructions of rendered random states), to judge the CVAE.
//!
//! `cargo run --release -p elast-runner --example htm_samples -- MODEL OUT.png [N] [SEED]`

use elast_learn::htm::HtmModel;
use elast_sim::make_env;
use elast_sim::render::{save_png, tile_images};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(model), Some(out)) = (args.first(), args.get(1)) else {
        return Err("usage: htm_samples MODEL OUT.png [N] [SEED]".into());
    };
    let n: usize = args.get(2).map_or(Ok(48), |s| s.parse())?;
    let seed: u64 = args.get(3).map_or(Ok(0), |s| s.parse())?;
    let mut m = HtmModel::load(model)?;
    let s = m.meta().image_size;
    let px = s * s * 3;
    let mut env = make_env(&m.meta().env, None, s)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    env.sample_context(&mut rng);
    let mut scene = vec![0u8; px];
    env.render_scene(&mut scene)?;
    m.set_scene(&scene)?;
    let samples = m.sample_images(n, &mut rng)?;
    let mut real = vec![0u8; n * px];
    for f in real.chunks_exact_mut(px) {
        env.reset(&mut rng);
        env.render(f)?;
    }
    let recon = m.reconstruct(&real)?;
    // How the aggregate posterior of these states compares with the prior
    // N(0, I) in the latent dimensions the CVAE uses.
    let x = elast_learn::htm::nets::unit_images(&real, s)?;
    let c = m
        .meta()
        .context
        .then(|| {
            elast_learn::htm::nets::unit_images(&scene, s)
                .map(|t| t.expand([n as i64, 3, s as i64, s as i64], false))
        })
        .transpose()?;
    let (mu, logvar) = tch::no_grad(|| m.cvae().posterior(&x, c.as_ref(), false));
    let var_mu = Vec::<f32>::try_from(mu.var_dim(0, false, false))?;
    let mean_var = Vec::<f32>::try_from(logvar.exp().mean_dim(0, false, tch::Kind::Float))?;
    let mut dims: Vec<usize> = (0..var_mu.len()).collect();
    dims.sort_by(|&a, &b| var_mu[b].total_cmp(&var_mu[a]));
    for &d in dims.iter().take(8) {
        println!(
            "latent {d:>3}: var of posterior means {:.3}, mean posterior variance {:.4}, aggregate {:.3} (prior 1)",
            var_mu[d],
            mean_var[d],
            var_mu[d] + mean_var[d]
        );
    }
    let tiles: Vec<Vec<u8>> = samples
        .chunks_exact(px)
        .chain(real.chunks_exact(px))
        .chain(recon.chunks_exact(px))
        .map(<[u8]>::to_vec)
        .collect();
    let (w, h, rgb) = tile_images(&tiles, s, 12);
    save_png(std::path::Path::new(out), w, h, &rgb)?;
    println!("{out}: {n} samples, then {n} rendered states and their reconstructions");
    Ok(())
}
