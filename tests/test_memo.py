"""``Memo``: the oldest values dropped first, by count and by the byte budget."""

from taguchi_tune._memo import Memo


def test_the_oldest_value_goes_first_when_full() -> None:
    memo: Memo[int] = Memo(2)
    memo.put("a", 1)
    memo.put("b", 2)
    memo.put("c", 3)
    assert (memo.get("a"), memo.get("b"), memo.get("c"), len(memo)) == (None, 2, 3, 2)
    memo.put("b", 20)  # put again: now the newest
    memo.put("d", 4)
    assert (memo.get("b"), memo.get("c"), memo.get("d")) == (20, None, 4)


def test_the_byte_budget_drops_values_and_refuses_one_too_large() -> None:
    memo: Memo[bytes] = Memo(10, max_bytes=10, size=len)
    memo.put("a", b"12345")
    memo.put("b", b"1234")
    memo.put("c", b"123")  # 5 + 4 + 3 > 10: "a" goes
    assert (memo.get("a"), memo.get("b"), memo.get("c")) == (None, b"1234", b"123")
    memo.put("big", b"12345678901")  # alone over the budget: not kept, nothing dropped
    assert memo.get("big") is None and len(memo) == 2
    memo.clear()
    assert len(memo) == 0
