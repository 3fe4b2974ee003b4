//! With the `hypre` feature: compiles the C entry point into hypre (csrc/hypre_pcg.c) and links
//! libHYPRE and MPI. Without it: nothing. Where the libraries are found:
//! - `HYPRE_DIR`: a hypre installation with `include/` and `lib/` (default: Debian's
//!   libhypre-dev, headers in /usr/include/hypre, library on the linker's path);
//! - MPI: `pkg-config mpi-c` (Debian's Open MPI), else `mpicc --showme:compile/link`.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "hypre")]
    hypre::build();
}

#[cfg(feature = "hypre")]
mod hypre {
    use std::env;
    use std::path::PathBuf;
    use std::process::Command;

    pub fn build() {
        println!("cargo:rerun-if-env-changed=HYPRE_DIR");
        println!("cargo:rerun-if-changed=csrc/hypre_pcg.c");
        let mut build = cc::Build::new();
        build.file("csrc/hypre_pcg.c").opt_level(2).warnings(true);
        match env::var_os("HYPRE_DIR") {
            Some(dir) => {
                let dir = PathBuf::from(dir);
                build.include(dir.join("include"));
                println!(
                    "cargo:rustc-link-search=native={}",
                    dir.join("lib").display()
                );
            }
            None => {
                build.include("/usr/include/hypre");
            }
        }
        let (include, link) = mpi_flags();
        for flag in include.split_whitespace() {
            if let Some(path) = flag.strip_prefix("-I") {
                build.include(path);
            }
        }
        build.compile("mpsflow_hypre");
        println!("cargo:rustc-link-lib=HYPRE");
        for flag in link.split_whitespace() {
            if let Some(path) = flag.strip_prefix("-L") {
                println!("cargo:rustc-link-search=native={path}");
            } else if let Some(lib) = flag.strip_prefix("-l") {
                println!("cargo:rustc-link-lib={lib}");
            }
        }
    }

    /// (compile flags, link flags) of the MPI the hypre library was built with.
    fn mpi_flags() -> (String, String) {
        let run = |cmd: &str, args: &[&str]| -> Option<String> {
            let out = Command::new(cmd).args(args).output().ok()?;
            out.status
                .success()
                .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
        };
        if let (Some(c), Some(l)) = (
            run("pkg-config", &["--cflags", "mpi-c"]),
            run("pkg-config", &["--libs", "mpi-c"]),
        ) {
            return (c, l);
        }
        if let (Some(c), Some(l)) = (
            run("mpicc", &["--showme:compile"]),
            run("mpicc", &["--showme:link"]),
        ) {
            return (c, l);
        }
        panic!(
        "the `hypre` feature needs MPI and hypre: neither `pkg-config mpi-c` nor `mpicc --showme` \
         answered (on Debian: apt-get install libhypre-dev)"
    );
    }
}
