"""The Newton backend's fallbacks are a list fixed by its settings, each increment taking those for
its kind (static or dynamic), its law (associated or not) and its first attempt; its failure reasons
are an enum whose values are the words the info always had."""

import json

import pytest

from pfemkit_plugins.newton.backend import FailureReason, NewtonBackend, NewtonSettings

SUBSTITUTE = "the substitute path"
DIRECT = "the direct attempt"
STRENGTH = "continuation in the strength factors from 1"
FLOW = "continuation in the flow rule"


def names(settings, dynamic, associated, first):
    return [f.name for f in NewtonBackend(NewtonSettings(**settings)).fallbacks(dynamic, associated, first)]


@pytest.mark.parametrize(
    ("settings", "dynamic", "associated", "first", "expected"),
    [
        # static: the first attempt is always the direct one
        ({}, False, True, "direct", [STRENGTH]),
        ({}, False, False, "direct", [SUBSTITUTE, FLOW, STRENGTH]),
        ({"continuation": False}, False, True, "direct", []),
        ({"continuation": False}, False, False, "direct", []),
        # dynamic, associated: the strength path only
        ({}, True, True, "direct", [STRENGTH]),
        ({"continuation": False}, True, True, "direct", []),
        # dynamic, non-associated: the strength path before the flow rule
        ({"dynamic_nonassociated": "direct"}, True, False, "direct", [STRENGTH, FLOW]),
        ({"dynamic_nonassociated": "substitute"}, True, False, "substitute", [STRENGTH, FLOW]),
        ({"dynamic_nonassociated": "direct", "continuation": False}, True, False, "direct", []),
        # 'auto': after the watched direct attempt the substitute path; started on the substitute
        # path, the direct attempt
        ({}, True, False, "auto", [SUBSTITUTE, STRENGTH, FLOW]),
        ({}, True, False, "substitute", [DIRECT, STRENGTH, FLOW]),
        ({"continuation": False}, True, False, "auto", [SUBSTITUTE]),
        ({"continuation": False}, True, False, "substitute", [DIRECT]),
    ],
)
def test_the_fallbacks_of_each_kind_of_increment(settings, dynamic, associated, first, expected):
    assert names(settings, dynamic, associated, first) == expected


def test_the_fallback_list_is_built_once_and_calls_the_backends_own_strategies():
    backend = NewtonBackend(NewtonSettings())
    chain = backend.fallbacks(True, False, "auto")
    # the strategies built with the backend, taken again by every increment (not made anew)
    assert all(a is b for a, b in zip(chain, backend.fallbacks(True, False, "auto"), strict=True))
    assert all(any(f is g for g in backend._fallbacks[True]) for f in chain)
    assert [f.run for f in chain] == [backend._substitute_path, backend._continuation, backend._flow_continuation]


def test_failure_reasons_are_the_words_the_info_always_had():
    words = {
        "": FailureReason.NONE,
        "max_iter": FailureReason.MAX_ITER,
        "budget": FailureReason.BUDGET,
        "singular": FailureReason.SINGULAR,
        "non-finite": FailureReason.NON_FINITE,
        "local": FailureReason.LOCAL,
        "blow-up": FailureReason.BLOW_UP,
        "stall": FailureReason.STALL,
        "no progress": FailureReason.NO_PROGRESS,
        "diverging": FailureReason.DIVERGING,
        "continuation": FailureReason.CONTINUATION,
    }
    assert set(words.values()) == set(FailureReason)
    for word, reason in words.items():
        assert FailureReason(word) is reason and reason == word and f"{reason}" == word
        assert json.dumps({"failure": reason}) == json.dumps({"failure": word})
