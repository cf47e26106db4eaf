"""Coordinate search, an example strategy in one file (docs/extending.md): importing it registers
``strategy = "coordinate"``, whose one option ``budget`` caps the experiments after the baseline."""
from taguchi_tune.errors import InputError
from taguchi_tune.tuning import Batch, Candidate, Proposal, Stop, Strategy, register


class CoordinateSearch(Strategy):
    """Each batch moves every gain one step down and one up from the best gain set measured so
    far; the step is the first window's level spacing, halved every batch."""

    name = "coordinate"
    def __init__(self, context):
        own = dict(context.options.get("options") or {})
        if unknown := sorted(set(own) - {"budget"}):
            raise InputError(f"strategy coordinate: unknown option(s) {', '.join(unknown)}")
        self.budget = int(own.get("budget", 60))
        self.steps = {slot: w.levels[1] - w.levels[0] for slot, w in context.windows.items()}

    def result(self, history):  # the best measured gain set; a trip is penalised, not dropped
        spec, ref = history.spec, history.start.y
        tried = [spec.measurement(c.gains, {a: m.y[a][i] for a in spec.axes}, reference=ref)
                 for m in history.batches for i, c in enumerate(m.batch.candidates)]
        return max([history.start, *tried], key=lambda m: m.mean_sn())

    def propose(self, history):
        spec, best, n = history.spec, self.result(history).gains, len(history.batches)
        factors, candidates = {f.name: f for f in spec.factors}, []
        for (axis, name), step in self.steps.items():
            for sign in (-1, 1):
                gains = {a: dict(g) for a, g in best.items()}
                gains[axis][name] = factors[name].clip(gains[axis][name] + sign * step / 2**n)
                candidates.append(Candidate(gains, f"c{len(candidates) + 1}"))
        runs, spent = len(spec.noise_levels), sum(len(m.y[spec.axes[0]]) for m in history.batches)
        if (spent + len(candidates)) * runs > self.budget:
            return Proposal(Stop(f"budget of {self.budget} experiments spent"))
        return Proposal(Batch("trial", f"{spec.name} sweep {n + 1}", f"{spec.key}/sweep{n + 1}",
                              tuple(candidates)))


register("coordinate", CoordinateSearch)
