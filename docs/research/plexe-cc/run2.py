import libsumo as t, json, sys
from scen import *
name=sys.argv[1]; N=int(sys.argv[2]); extra=sys.argv[3:]
sc=SCEN[name]
P="carFollowModel."
def sp(v,k,val): t.vehicle.setParameter(v,P+k,str(val))
def gp(v,k): return t.vehicle.getParameter(v,P+k)
t.start(["sumo","-c","sim.sumocfg"]+extra)
ids=["v0","v1","v2","v3"]
pos={"v0":X0}; pos["v1"]=pos["v0"]-L-MG-5.0; pos["v2"]=pos["v1"]-L-MG-(2+0.5*V0); pos["v3"]=pos["v2"]-L-MG-5.0
for v in ids: t.vehicle.add(v,"r",departPos=str(pos[v]),departSpeed=str(V0),typeID="cc")
t.simulationStep()
for v,d in sc["ccds"].items():
    if d is not None: sp(v,"ccds",d)
sp("v0","ccac",1)
sp("v1","ccaf","1:v0:v0"); sp("v1","ccac",2)
sp("v2","ccaf","1:v0:v1"); sp("v2","ccac",4)
sp("v3","ccaf","1:v0:v2"); sp("v3","ccac",6)
def snap():
    r={"t":t.simulation.getTime()}
    for v in ids:
        sa=gp(v,"ccsa").split(":")
        r[v]=dict(x=t.vehicle.getLanePosition(v),v=t.vehicle.getSpeed(v),a=t.vehicle.getAcceleration(v),u=float(sa[2]),sf=t.vehicle.getSpeedFactor(v))
    return r
log=[snap()]
for k in range(N):
    tt=t.simulation.getTime()
    for (te,v,key,val) in sc["events"]:
        if abs(tt-te)<1e-9: sp(v,key,val)
    t.simulationStep(); log.append(snap())
t.close()
json.dump(log,open(f"log_{name}{'_'.join(extra).replace('-','')}.json","w"))
print(name, "steps",len(log), {v:(round(log[-1][v]["x"],3),round(log[-1][v]["v"],4)) for v in ids}, "sf0", log[0]["v0"]["sf"])
