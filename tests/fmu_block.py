"""An FMI 2.0 co-simulation FMU driven through fmpy as a `Block` (core/block.py), for the tests of the C FMUs.

    block = FMUBlock(path, start_values={"noise": False}, logger_messages=list)
    block.step(t, dt, u) -> outputs after the step; block.outputs(); block.close()

Real inputs and outputs in the order of the model description; start values may be Real, Integer or Boolean.
FMI log messages are appended to `messages`.
"""
from __future__ import annotations

import shutil

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE
from fmpy.fmi2 import fmi2CallbackFreeMemoryTYPE, calloc, free

from flexsat.core.block import Block


class FMUBlock(Block):
    def __init__(self, path, start_values: dict | None = None, guid: str | None = None):
        self.md = read_model_description(str(path))
        self.unzip = extract(str(path))
        self.messages: list[str] = []
        self._keep = []
        variables = self.md.modelVariables
        self.by_name = {v.name: v for v in variables}
        self.inputs = [v for v in variables if v.causality == "input"]
        self.outs = [v for v in variables if v.causality == "output"]
        self.input_names = [v.name for v in self.inputs]
        self.output_names = [v.name for v in self.outs]
        self.input_units = [v.unit for v in self.inputs]
        self.output_units = [v.unit for v in self.outs]
        self._in_refs = [v.valueReference for v in self.inputs]
        self._out_refs = [v.valueReference for v in self.outs]
        self.fmu = FMU2Slave(guid=guid or self.md.guid, unzipDirectory=self.unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="test")
        self.fmu.instantiate(callbacks=self._callbacks())
        self.fmu.setupExperiment(startTime=0.0)
        self.set_start_values(start_values or {})
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self._y = np.array(self.fmu.getReal(self._out_refs))

    def _callbacks(self):
        def log(env, name, status, category, message):
            self.messages.append(message.decode())

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._keep.append(cb)
        return cb

    def set_start_values(self, values: dict) -> None:
        for name, value in values.items():
            v = self.by_name[name]
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Boolean": self.fmu.setBoolean}
            setter[v.type]([v.valueReference], [value])

    def reset(self, seed=None) -> None:
        raise NotImplementedError("FMUBlock: instantiate a new block instead")

    def step(self, t: float, dt: float, u) -> np.ndarray:
        self.fmu.setReal(self._in_refs, list(map(float, u)))
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        self._y = np.array(self.fmu.getReal(self._out_refs))
        return self._y

    def outputs(self) -> np.ndarray:
        return self._y

    def get_state(self) -> dict:
        """The FMU's serialized whole state (fmi2SerializeFMUstate) and the last outputs."""
        state = self.fmu.getFMUstate()
        blob = self.fmu.serializeFMUstate(state)
        self.fmu.freeFMUstate(state)
        return {"fmu": blob, "outputs": self._y.copy()}

    def set_state(self, state: dict) -> None:
        restored = self.fmu.deSerializeFMUstate(state["fmu"])
        self.fmu.setFMUstate(restored)
        self.fmu.freeFMUstate(restored)
        self._y = state["outputs"].copy()

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)
