//! `farm-worker`: traces leased tiles for a coordinator. The network side arrives with the farm (issue 5).

fn main() -> anyhow::Result<()> {
    anyhow::bail!("farm-worker: the farm is not built yet; use `farm render` to render locally")
}
