"""A progress bar over the range of the continued parameter, outside the compiled loop."""


class Progress:
    """A tqdm bar over the range of the continued parameter, outside the compiled loop."""

    def __init__(self, lo: float, hi: float, name: str, enabled: bool):
        self.lo, self.span, self.name, self.best = lo, hi - lo, name, 0.0
        self.bar = None
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=1000,
                desc="frequency response: starting (the first run compiles)",
                bar_format="{desc} {percentage:3.0f}%|{bar}| [{elapsed}]",
            )

    def update(self, state, high=None) -> None:
        """Show the run from the range start (and the one from its end, if any)."""
        if self.bar is None:
            return
        n = int(state.branch.n)
        if n == 0:
            return
        lam = float(state.branch.u[n - 1, 2])
        covered = (lam - self.lo) / self.span
        where = f"{self.name} = {lam:.4f}"
        if high is not None and int(high.branch.n) > 0:
            n_high = int(high.branch.n)
            lam_high = float(high.branch.u[n_high - 1, 2])
            covered += (self.lo + self.span - lam_high) / self.span
            n += n_high
            where = f"{self.name} = {lam:.4f} and {lam_high:.4f}"
        self.best = max(self.best, min(1.0, max(0.0, covered)))
        self.bar.set_description_str(f"frequency response: {where}, {n} points", refresh=False)
        self.bar.update(round(1000 * self.best) - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
