"""PX4 parameters through MAVSDK's param plugin: the part of `PX4Link` (`PX4Parameters`, a
mixin) that reads and sets them, with each parameter's type (float or int) learnt by reading it
and kept (why: `_param_call`). Uses the link's `_param` plugin, `_param_types`, `name` and
`_require`."""

from __future__ import annotations

import asyncio

from mavsdk.plugins.param import ParamError, ParamResult

from gcs_plugin.errors import LinkError, LinkTimeout

# a float call on an int parameter: MAVSDK says WRONG_TYPE for the sim's PARAM_VALUE and
# TYPE_MISMATCH for PX4's own answer (measured on PX4 SITL with COM_OBL_RC_ACT, an INT32)
_WRONG_TYPE = frozenset({ParamResult.WRONG_TYPE, ParamResult.TYPE_MISMATCH})


class PX4Parameters:
    """`PX4Link`'s parameters (a mixin): `get_param`, `set_param`."""

    async def get_param(self, name: str, timeout_s: float = 10.0) -> float:
        """A PX4 parameter's value (float or int parameters; ints come back as float)."""
        self._require("get_param")
        return await self._param_call("get_param", name, None, timeout_s)

    async def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        self._require("set_param")
        await self._param_call("set_param", name, value, timeout_s)

    async def _param_call(self, step: str, name: str, value: float | None, timeout_s: float):
        """MAVSDK's param plugin has no async variant: run it in a thread, with a timeout.

        A parameter's type (float or int) is learnt by reading it (a read of the wrong type is
        refused by MAVSDK locally) and kept, and a value is always set with that type: a set
        of the wrong type reaches PX4, which answers PARAM_ERROR ("param types mismatch"), and
        MAVSDK's parameter queue then mis-attributed the next answers (seen on PX4 SITL: the
        MIS_TAKEOFF_ALT set after it was lost, PX4 took off to its 2.5 m default)."""
        p, types = self._param, self._param_types

        def read() -> float:
            if types.get(name) != "int":
                try:
                    v = float(p.get_param_float(name))
                    types[name] = "float"
                    return v
                except ParamError as exc:
                    if exc.result not in _WRONG_TYPE:
                        raise
            v = float(p.get_param_int(name))
            types[name] = "int"
            return v

        def work():
            if value is None or name not in types:
                got = read()
                if value is None:
                    return got
            if types[name] == "int":
                p.set_param_int(name, round(value))
            else:
                p.set_param_float(name, float(value))
            return None

        try:
            return await asyncio.wait_for(asyncio.to_thread(work), timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, f"{step} {name}", timeout_s) from None
        except ParamError as exc:
            if exc.result == ParamResult.TIMEOUT:
                raise LinkTimeout(self.name, f"{step} {name}", timeout_s) from exc
            raise LinkError(self.name, f"{step} {name}", exc.result.name) from exc
