import libsumo as t
t.start(["sumo","-c","sim.sumocfg","--no-step-log","true"])
t.vehicle.add("v0","r",departPos="300",departSpeed="20",typeID="cc")
t.vehicle.add("v1","r",departPos="280",departSpeed="20",typeID="cc")
t.simulationStep()
P="carFollowModel."
for v in ("v0","v1"):
    print(v, "ccac", t.vehicle.getParameter(v,P+"ccac"), "ccds", t.vehicle.getParameter(v,P+"ccds"), "ccsp", t.vehicle.getParameter(v,P+"ccsp"), "ccaht", t.vehicle.getParameter(v,P+"ccaht"))
    print(" ccsa", t.vehicle.getParameter(v,P+"ccsa"))
    print(" ccrd", t.vehicle.getParameter(v,P+"ccrd"))
    for k in ["ccacc","cccr","cclc","ccxi","ccon","ccc1","cctau","ccph","ccumin","ccvd"]:
        try: print("  ",k, repr(t.vehicle.getParameter(v,P+k)))
        except Exception as e: print("  ",k,"ERR",e)
print("leader", t.vehicle.getLeader("v1",250), "pos", t.vehicle.getLanePosition("v0"), t.vehicle.getLanePosition("v1"))
print("speedfactor", t.vehicle.getSpeedFactor("v0"), t.vehicle.getAllowedSpeed("v0"))
t.close()
