"""StrEnum: members read, print, format and serialise as their plain value."""
import json

from driveby_common.kinds import StrEnum


class Colour(StrEnum):
    RED = 'red'
    DARK_BLUE = 'dark blue'


def test_members_are_their_value_everywhere():
    assert Colour.RED == 'red' and 'red' == Colour.RED
    assert str(Colour.DARK_BLUE) == 'dark blue'
    assert f'{Colour.RED} car' == 'red car'
    assert f'[{Colour.RED:>5}]' == '[  red]'
    assert json.dumps({'c': Colour.DARK_BLUE}) == '{"c": "dark blue"}'
    assert Colour('red') is Colour.RED
    assert {Colour.RED: 1}['red'] == 1
