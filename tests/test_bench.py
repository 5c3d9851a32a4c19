"""The benchmark helpers of :mod:`bvhlab.lab.bench` (the measurements themselves are not tests)."""

from bvhlab.lab.bench import best_of_rounds, timed_rounds


def test_best_of_rounds_times_every_run_once_a_round_after_a_warm_up():
    calls = []
    durations = {"a": [9, 2, 5, 3], "b": [1, 7, 4, 6]}  # per call: the warm-up, then 3 rounds
    clock_now = [0.0]

    def make(name):
        def run():
            calls.append(name)
            clock_now[0] += durations[name][sum(c == name for c in calls) - 1]

        return run

    best = best_of_rounds([make("a"), make("b")], 3, clock=lambda: clock_now[0])
    # one untimed round, then each round runs both, starting one run later than the last
    assert calls == ["a", "b", "a", "b", "b", "a", "a", "b"]
    assert best == [2, 4]  # the warm-up's 9 and 1 are not counted


def test_best_of_rounds_rotates_which_run_goes_first():
    calls = []
    runs = [lambda name=name: calls.append(name) for name in "abc"]
    best_of_rounds(runs, 3, clock=lambda: 0.0)
    assert calls == list("abc") + list("abc") + list("bca") + list("cab")


def test_timed_rounds_keeps_each_rounds_time_in_its_runs_column():
    clock_now = [0.0]
    costs = {"a": iter([5, 1, 2, 3]), "b": iter([6, 4, 7, 8])}  # warm-up, then three rounds

    def make(name):
        def run():
            clock_now[0] += next(costs[name])

        return run

    seconds = timed_rounds([make("a"), make("b")], 3, clock=lambda: clock_now[0])
    assert seconds.shape == (3, 2)
    assert seconds[:, 0].tolist() == [1, 2, 3] and seconds[:, 1].tolist() == [4, 7, 8]
