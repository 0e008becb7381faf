import libsumo as t, json, sys
P="carFollowModel."
def sp(v,k,val): t.vehicle.setParameter(v,P+k,str(val))
def gp(v,k): return t.vehicle.getParameter(v,P+k)
args=["sumo","-c","sim.sumocfg"]+sys.argv[2:]
t.start(args)
L=4.0; MG=1.5
x0=500.0
ids=["v0","v1","v2","v3"]
pos={"v0":x0}
pos["v1"]=pos["v0"]-L-MG-5.0        # CACC spacing 5
pos["v2"]=pos["v1"]-L-MG-(2+0.5*20) # PLOEG 2+h v
pos["v3"]=pos["v2"]-L-MG-5.0        # FLATBED d=5
for v in ids:
    t.vehicle.add(v,"r",departPos=str(pos[v]),departSpeed="20",typeID="cc")
t.simulationStep()
sp("v0","ccds",25); sp("v0","ccac",1)
for v in ids[1:]: sp(v,"ccds",40)
sp("v1","ccaf","1:v0:v0"); sp("v1","ccac",2)
sp("v2","ccaf","1:v0:v1"); sp("v2","ccac",4)
sp("v3","ccaf","1:v0:v2"); sp("v3","ccac",6)
log=[]
def snap():
    r={"t":t.simulation.getTime()}
    for v in ids:
        sa=gp(v,"ccsa").split(":")
        r[v]=dict(x=t.vehicle.getLanePosition(v),v=t.vehicle.getSpeed(v),a=t.vehicle.getAcceleration(v),u=float(sa[2]),gx=t.vehicle.getPosition(v)[0])
    return r
log.append(snap())
N=int(sys.argv[1]) if len(sys.argv)>1 else 600
for k in range(N):
    tt=t.simulation.getTime()
    if abs(tt-10.0)<1e-9: sp("v0","ccds",15)
    if abs(tt-25.0)<1e-9: sp("v0","ccfa","1:-3")
    if abs(tt-28.0)<1e-9: sp("v0","ccfa","0:0"); sp("v0","ccds",28)
    t.simulationStep()
    log.append(snap())
t.close()
json.dump(log,open("platoon_log.json","w"))
print("steps",len(log), "last", log[-1]["t"], {v:(round(log[-1][v]["x"],3),round(log[-1][v]["v"],4)) for v in ids})
