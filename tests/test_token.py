import pytest

from console.web.token import MIN_TOKEN_CHARS, check_token, token_for


@pytest.mark.parametrize("token", ["", "x", "y" * (MIN_TOKEN_CHARS - 1)])
def test_a_short_token_is_refused_naming_what_gave_it(token):
    with pytest.raises(ValueError, match=f"--replay-token must be at least {MIN_TOKEN_CHARS}"):
        check_token(token, "--replay-token")


def test_a_long_enough_token_is_kept_and_none_is_none():
    assert check_token("z" * MIN_TOKEN_CHARS) == "z" * MIN_TOKEN_CHARS
    assert check_token(None) is None


def test_off_loopback_a_token_is_generated_on_loopback_none():
    assert token_for("127.0.0.1", None) is None
    made = token_for("0.0.0.0", None)
    assert made is not None and len(made) >= MIN_TOKEN_CHARS
    assert token_for("0.0.0.0", None) != made  # random each time
    assert token_for("0.0.0.0", "k" * 20) == "k" * 20
    with pytest.raises(ValueError):
        token_for("0.0.0.0", "short")
