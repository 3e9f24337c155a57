//! The recipe: what corpus to build, from what, and how.
//!
//! A recipe is a TOML file (every field is documented in
//! `schemas/recipe.md`, with its default and the thesis section it comes
//! from). It is read in two steps, after ripgrep's flags: [`RawRecipe`]
//! mirrors the file and only validates (unknown keys and bad values are
//! errors naming the key and what is allowed); [`Plan`] is the resolved
//! form the pipeline runs (absolute paths, the registration preset merged
//! with the recipe's overrides, frame transforms). Paths in a recipe are
//! relative to the recipe file.

mod paths;
mod plan;
mod raw;
mod resolve;

pub use plan::Plan;
pub use raw::{
    default_registration_landmarks, is_semver, FeaturesRecipe, InputMode, LandmarkSource,
    PriorModel, RawCorpus, RawInput, RawLandmarks, RawRecipe, RawReference, RawRegister,
    SplitParams, SynthInput, DEFAULT_GLOB,
};

/// `[clean]` (defined with the cleaning it sets).
pub use crate::mesh::clean::CleanParams;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Result;
    use crate::geometry::smooth::TaubinParams;
    use crate::register::RegisterParams;

    fn load(text: &str) -> Result<Plan> {
        let dir = std::env::temp_dir().join(format!("fc-recipe-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("r{}.toml", blake3::hash(text.as_bytes()).to_hex()));
        std::fs::write(&p, text).unwrap();
        Plan::load(&p)
    }

    const MIN: &str = "[corpus]\nname = \"t\"\noutput = \"out\"\n[input]\nmode = \"synth\"\n";

    #[test]
    fn minimal_synth_recipe_gets_defaults() {
        let p = load(MIN).unwrap();
        assert_eq!(p.preset, "default");
        assert_eq!(p.register, RegisterParams::default());
        assert_eq!(p.smooth, TaubinParams::default());
        assert!(p.output.is_absolute());
        assert!(p.reference_mesh.ends_with("out/synth/reference.off"));
    }

    #[test]
    fn overrides_merge_into_the_preset() {
        let p = load(&format!(
            "{MIN}[register]\npreset = \"thesis\"\n[register.icp]\niterations = 7\n"
        ))
        .unwrap();
        assert_eq!(p.register.icp.iterations, 7);
        assert_eq!(p.register.icp.alpha, 0.2);
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_key() {
        let e = load(&format!("{MIN}colour = 1\n")).unwrap_err().to_string();
        assert!(e.contains("colour") && e.contains("line"), "{e}");
        let e = load(&format!("{MIN}[register.icp]\nalpah = 0.3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("alpah"), "{e}");
        let e = load(&format!("{MIN}[register.icp]\nalpha = 3.0\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("register.icp.alpha"), "{e}");
        let e = load(&format!("{MIN}[smooth]\nmu = 0.2\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("smooth.mu"), "{e}");
        let e = load(&MIN.replace("synth\"", "synth\"\nup = \"+q\""))
            .unwrap_err()
            .to_string();
        assert!(e.contains("+q"), "{e}");
        let e = load(&format!("{MIN}[register]\npreset = \"fast\"\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("register.preset"), "{e}");
    }

    /// Every count-like key is bounded: values that had hung a build or
    /// filled the disk are refused, the message naming the key and the
    /// allowed range.
    #[test]
    fn count_like_keys_are_bounded_with_their_range() {
        for (table, needle) in [
            (
                "[register.icp]\niterations = 1000000",
                "register.icp.iterations = 1000000 is out of range: allowed 0 to 1000",
            ),
            (
                "[register.icp]\nsmooth_passes = 1000000000",
                "register.icp.smooth_passes = 1000000000 is out of range",
            ),
            (
                "[register.refit]\nrounds = 100000000",
                "register.refit.rounds = 100000000 is out of range",
            ),
            (
                "[register.refit]\nsamples = 1000000000",
                "register.refit.samples = 1000000000 is out of range: allowed 10 to 2000",
            ),
            (
                "[smooth]\niterations = 4000000000",
                "smooth.iterations = 4000000000 is out of range",
            ),
            ("[despike]\niterations = 1000000000", "despike.iterations"),
            (
                "[input]\nmax_vertices = 0",
                "input.max_vertices = 0 is out of range: allowed 1 to",
            ),
            (
                "[input.synth]\nfaces = 1000000000000",
                "input.synth.faces = 1000000000000 is out of range: allowed 1 to 1000",
            ),
            (
                "[input.synth]\nfaces = 1000\nscan_vertices = 1000000",
                "scan vertices in all is out of range",
            ),
            (
                "[train]\nrecentre = 1000000000",
                "recentre = 1000000000 is out of range: allowed 0 to 100",
            ),
            (
                "[train]\ncluster_size = 1000000000",
                "cluster_size = 1000000000 is out of range",
            ),
            (
                "[train.mlp]\nepochs = 1000000000",
                "mlp.epochs = 1000000000 is out of range",
            ),
            (
                "[train.adaboost]\nrounds = 1000000000",
                "adaboost.rounds = 1000000000 is out of range",
            ),
            ("[gates]\nmin_coverage = 2.0", "gates.min_coverage"),
        ] {
            let text = if table.starts_with("[input]") {
                MIN.replace("[input]\n", &format!("{table}\n"))
            } else {
                format!("{MIN}{table}\n")
            };
            let e = load(&text)
                .err()
                .unwrap_or_else(|| panic!("accepted: {table}"))
                .to_string();
            assert!(e.contains(needle), "{table}: expected `{needle}` in: {e}");
        }
        // The defaults and the thesis's settings are within the bounds.
        load(&format!("{MIN}[register]\npreset = \"thesis\"\n")).unwrap();
    }
}
